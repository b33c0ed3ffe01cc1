"""The one shard-spec resolver and tar reader (slotnet.shardio): every spec evaluation accepts also trains.

Training once read ``start.jpeg`` members as a missing ``start.jpg`` (every sample bad) and knew
no brace lists or ``.txt`` shard lists; these tests train on exactly such data.
"""
from __future__ import annotations

import io
import tarfile
from pathlib import Path

import numpy as np
import pytest

from slotnet.errors import UserError
from slotnet.shardio import (
    ShardReadError,
    iter_tar_samples,
    manifest_count,
    normalise_field,
    normalise_fields,
    resolve_shards,
    split_member_name,
)
from slotnet.triplets import decode_triplet
from tests.helpers.paths import REPO_ROOT
from train.decoding import decode_for_training
from train.stream import TripletStream
from train.testing import write_toy_dataset

REPO = REPO_ROOT
CPU_TINY = REPO / "configs" / "slotnet_cpu_tiny.yaml"


def _jpeg_fields(key: str, sample: dict) -> dict:
    """Rename start.jpg -> start.jpeg and end.jpg -> END.JPEG (what a camera pipeline may write)."""
    renamed = {k: v for k, v in sample.items() if k not in ("start.jpg", "end.jpg")}
    renamed["start.jpeg"] = sample["start.jpg"]
    renamed["END.JPEG"] = sample["end.jpg"]
    return renamed


@pytest.fixture(scope="module")
def jpeg_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two train shards whose image members are ``KEY.start.jpeg`` / ``KEY.END.JPEG``."""
    return write_toy_dataset(tmp_path_factory.mktemp("jpeg"), splits=("train", "train"), per_shard=4, size=48,
                             corrupt=_jpeg_fields)


def test_field_names_are_normalised() -> None:
    assert normalise_field("start.jpeg") == "start.jpg" and normalise_field("END.JPEG") == "end.jpg"
    assert normalise_field("mask.PNG") == "mask.png" and normalise_field("json") == "json"
    assert normalise_field("jpeg") == "jpg"
    assert split_member_name("a/b/KEY_1.start.JPEG") == ("a/b/KEY_1", "start.jpg")
    assert split_member_name("dir.x/KEY.mask.png") == ("dir.x/KEY", "mask.png")  # the first dot of the base name
    assert split_member_name("README") is None
    sample = normalise_fields({"__key__": "k", "__url__": "u", "start.jpg": b"a", "start.jpeg": b"b", "Mask.png": b"m"})
    assert sample == {"__key__": "k", "__url__": "u", "start.jpg": b"a", "mask.png": b"m"}


def test_jpeg_members_decode_in_the_tar_reader_and_in_training(jpeg_data: Path) -> None:
    shard = str(jpeg_data / "train-0000.tar")
    with tarfile.open(shard) as tar:
        assert "s0_000.start.jpeg" in tar.getnames() and "s0_000.END.JPEG" in tar.getnames()
    samples = list(iter_tar_samples(shard))
    assert [s["__key__"] for s in samples] == [f"s0_{i:03d}" for i in range(4)]
    assert {"start.jpg", "end.jpg", "mask.png", "json"} <= set(samples[0]) and samples[0]["__url__"] == shard
    triplet = decode_triplet(samples[0])
    # The webdataset reader of training lower-cases but keeps .jpeg: decoding must accept it.
    raw = {"__key__": "s0_000", "__url__": shard, "start.jpeg": samples[0]["start.jpg"],
           "end.jpeg": samples[0]["end.jpg"], "mask.png": samples[0]["mask.png"], "json": samples[0]["json"]}
    decoded = decode_for_training(raw, 48, None, None)
    assert np.array_equal(decoded["start"], triplet.start) and np.array_equal(decoded["mask"], triplet.slot_mask)


def test_a_brace_list_of_jpeg_shards_streams_without_bad_samples(jpeg_data: Path) -> None:
    shards = resolve_shards(str(jpeg_data / "train-{0000..0001}.tar"))
    assert shards == [str(jpeg_data / "train-0000.tar"), str(jpeg_data / "train-0001.tar")]
    stream = TripletStream(shards, batch_size=2, image_size=32, seed=1, rank=0, world_size=1, num_streams=1,
                           segment_batches=4, start_batch=0, end_batch=4, augmentation=None, shuffle_buffer=4,
                           shuffle_initial=2, cache_mb=0)
    batches = list(stream)
    assert len(batches) == 4 and sum(b["bad"] for b in batches) == 0, [b["errors"] for b in batches]
    assert tuple(batches[0]["start"].shape) == (2, 3, 32, 32) and tuple(batches[0]["mask"].shape) == (2, 32, 32)


def test_train_cli_trains_on_a_txt_list_with_a_brace_list_of_jpeg_shards(jpeg_data: Path, tmp_path: Path) -> None:
    from accelerate.state import AcceleratorState, GradientState

    from train.cli import main as train_main

    listing = tmp_path / "shards.txt"
    listing.write_text(f"# the two jpeg shards\n{jpeg_data}/train-{{0000..0001}}.tar\n")
    run = tmp_path / "run"
    AcceleratorState._reset_state(reset_partial_state=True)
    GradientState._reset_state()
    try:
        code = train_main(["slotnet", "--config", str(CPU_TINY), f"data.train={listing}", f"output_dir={run}",
                           "model.image_size=32", "train.batch_size=2", "train.max_steps=2", "data.num_workers=0",
                           "data.shuffle_buffer=4", "data.shuffle_initial=2", "train.log_steps=1", "train.image_steps=0",
                           "train.lr_warmup_steps=1", "train.checkpointing_steps=2", "train.validation_steps=2",
                           "train.log_with=none"])
    finally:
        AcceleratorState._reset_state(reset_partial_state=True)
        GradientState._reset_state()
    assert code == 0 and (run / "final" / "config.json").is_file()


def test_resolve_shards_accepts_every_spec_form(tmp_path: Path) -> None:
    folder = write_toy_dataset(tmp_path / "d", splits=("train", "val", "train"), per_shard=1, size=16)
    train = [str(folder / "train-0000.tar"), str(folder / "train-0002.tar")]
    assert resolve_shards(folder, "train") == train
    assert resolve_shards(str(folder), "test") == []  # an empty split is empty, not an error
    assert len(resolve_shards(folder)) == 3
    assert resolve_shards(str(folder / "train-*.tar")) == train
    assert resolve_shards(str(folder / "train-{0000,0002}.tar")) == train
    assert resolve_shards([str(folder / "val-0001.tar"), str(folder / "train-0000.tar")]) == [
        str(folder / "val-0001.tar"), str(folder / "train-0000.tar")]
    plain = tmp_path / "tars"
    plain.mkdir()
    (plain / "b.tar").write_bytes((folder / "val-0001.tar").read_bytes())
    assert resolve_shards(plain) == [str(plain / "b.tar")]
    (tmp_path / "inner.txt").write_text(f"{folder}/train-0000.tar\n")
    (tmp_path / "outer.lst").write_text("inner.txt  # nested list, relative to this file\n\nd/val-*.tar\n")
    assert resolve_shards(tmp_path / "outer.lst") == [str(folder / "train-0000.tar"), str(folder / "val-0001.tar")]
    assert manifest_count(folder, "train") == 2 and manifest_count(folder / "train-0000.tar", "train") is None


@pytest.mark.parametrize("spec, message", [
    ("nowhere/*.tar", "matches no shard"),
    ("d/train-{0000..0009}.tar", "matches no shard"),
    ("empty.txt", "it is empty"),
    ("self.txt", "includes itself"),
    ("emptydir", "no .tar shards"),
])
def test_resolve_shards_errors_name_the_spec(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, spec: str, message: str) -> None:
    write_toy_dataset(tmp_path / "d", splits=("train",), per_shard=1, size=16)
    (tmp_path / "empty.txt").write_text("# nothing\n")
    (tmp_path / "self.txt").write_text("self.txt\n")
    (tmp_path / "emptydir").mkdir()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(UserError, match=message):
        resolve_shards(spec)


def _tar_bytes(members: list[tuple[str, bytes]]) -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name, data in members:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return buffer.getvalue()


def test_tar_reader_groups_members_and_reports_truncation(tmp_path: Path) -> None:
    members = [("__meta__.json", b"{}"), ("a.json", b"1"), ("a.mask.png", b"m"), ("b.json", b"2"), ("b.json", b"3"),
               ("c.start.jpg", b"x" * 600)]
    path = tmp_path / "s.tar"
    data = _tar_bytes(members)
    path.write_bytes(data)
    got = [(s["__key__"], sorted(k for k in s if not k.startswith("__"))) for s in iter_tar_samples(path)]
    # a repeated field starts a new sample (webdataset's rule); __meta__ members are not samples
    assert got == [("a", ["json", "mask.png"]), ("b", ["json"]), ("b", ["json"]), ("c", ["start.jpg"])]
    path.write_bytes(data[:5 * 1024 + 512 + 300])  # cut inside the data of c.start.jpg (5 members of 1 KiB before it)
    seen = []
    with pytest.raises(ShardReadError, match=r"s\.tar: truncated or corrupt tar after 3 samples.*sample c was skipped"):
        for sample in iter_tar_samples(path):
            seen.append(sample["__key__"])
    assert seen == ["a", "b", "b"]
    path.write_bytes(data[:5 * 1024])  # cut at a member boundary: no end-of-archive blocks
    with pytest.raises(ShardReadError, match="no end-of-archive blocks"):
        list(iter_tar_samples(path))
    with pytest.raises(ShardReadError, match="does not exist"):
        list(iter_tar_samples(tmp_path / "missing.tar"))
