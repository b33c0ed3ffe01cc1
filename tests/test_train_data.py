"""Training data stream: decoding, augmentation, bad samples, rank split, exact resumable position; losses."""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from slotnet.errors import SampleError
from slotnet.triplets import resolve_shards
from train.data import (
    Augmentation,
    DataState,
    TripletStream,
    decode_for_training,
    letterbox,
    make_train_loader,
)
from train.losses import bce_loss, dice_loss, mask_loss, target_at
from train.loop import lr_lambda
from train.testing import write_toy_dataset
from train.cli import load_train_config


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_toy_dataset(tmp_path_factory.mktemp("toy"), splits=("train",) * 4 + ("val",), per_shard=6, size=48)


def _stream(shards: list[str], **kw) -> TripletStream:
    args = dict(batch_size=2, image_size=32, seed=3, rank=0, world_size=1, num_streams=1, segment_batches=4,
                start_batch=0, end_batch=6, augmentation=None, shuffle_buffer=8, shuffle_initial=4)
    args.update(kw)
    return TripletStream(shards, **args)


def test_letterbox_pads_bottom_right_and_keeps_mask_binary() -> None:
    image = np.full((50, 100, 3), 200, np.uint8)
    boxed, valid = letterbox(image, 64, cv2.INTER_AREA)
    assert valid == (32, 64) and boxed.shape == (64, 64, 3)
    assert (boxed[:32] == 200).all() and (boxed[32:] == 0).all()
    mask = np.zeros((50, 100), np.uint8)
    mask[10:20, 30:40] = 1
    boxed_mask, _ = letterbox(mask, 64, cv2.INTER_NEAREST)
    assert set(np.unique(boxed_mask)) == {0, 1}
    # nearest: dest px i samples src floor(i * 100 / 64); rows 7..12 and cols 20..25 land in the square
    assert boxed_mask.sum() == 36 and boxed_mask[7:13, 20:26].all()


def test_augmentation_is_identical_for_start_and_end() -> None:
    rng = np.random.default_rng(0)
    start = rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)
    end = start.copy()
    end[4:8, 4:8] = 255
    mask = np.zeros((16, 16), bool)
    mask[4:8, 4:12] = True
    aug = Augmentation(hflip=1.0, brightness=0.3, contrast=0.3, saturation=0.3, hue_deg=20.0)
    out_start, out_end, out_mask = aug.photometric(start, end, mask, np.random.default_rng(5))
    assert (out_mask == mask[:, ::-1]).all()
    unchanged = np.ones((16, 16), bool)
    unchanged[4:8, 4:8] = False
    unchanged = unchanged[:, ::-1]
    # Pixels equal in start and end stay equal: the same colour transform was applied to both.
    assert (out_start[unchanged] == out_end[unchanged]).all()
    assert not (out_start == start[:, ::-1]).all()  # and it did change the colours
    assert (out_end[4:8, 8:12] != out_start[4:8, 8:12]).any()


def test_bad_samples_are_skipped_and_counted(tmp_path: Path) -> None:
    def corrupt(key: str, sample: dict) -> dict | None:
        if key == "s0_001":
            sample["start.jpg"] = b"not a jpeg"
        if key == "s0_003":
            del sample["mask.png"]
        return sample

    folder = write_toy_dataset(tmp_path / "bad", splits=("train",), per_shard=6, size=32, corrupt=corrupt)
    batches = list(_stream(resolve_shards(folder, "train"), batch_size=4, end_batch=1, shuffle_buffer=0))
    assert batches[0]["keys"] == ["s0_000", "s0_002", "s0_004", "s0_005"]
    assert batches[0]["bad"] == 2 and batches[0]["raw_pos"] == 6
    assert "s0_001" in batches[0]["errors"][0] and "mask.png" in batches[0]["errors"][1]


def test_ranks_get_disjoint_shards_and_the_same_number_of_batches(toy: Path) -> None:
    shards = resolve_shards(toy, "train")[:3]  # 3 shards on 2 ranks: 2 and 1
    per_rank = [list(_stream(shards, rank=r, world_size=2, end_batch=7)) for r in (0, 1)]
    assert [len(b) for b in per_rank] == [7, 7]
    keys = [{k for b in batches for k in b["keys"]} for batches in per_rank]
    assert not keys[0] & keys[1]
    assert {k.split("_")[0] for k in keys[0]} == {"s0", "s2"} and {k.split("_")[0] for k in keys[1]} == {"s1"}


@pytest.mark.parametrize("resume_at", [3, 4])  # inside a segment (replay) and at a segment start
def test_resumed_loader_with_workers_gives_the_same_batches(toy: Path, resume_at: int) -> None:
    cfg = load_train_config(None, ["data.num_workers=2", "train.batch_size=2", "data.shuffle_buffer=8",
                                   "data.shuffle_initial=4", "data.augment.hflip=0.5", "data.augment.brightness=0.3"])
    shards = resolve_shards(toy, "train")
    common = dict(image_size=32, rank=0, world_size=1, end_batch=9, segment_batches=4)
    full = list(make_train_loader(shards, cfg, start_batch=0, **common))
    assert [b["index"] for b in full] == list(range(9))
    state = DataState()
    for batch in full[:resume_at]:
        state.consume(batch)
    restored = DataState()
    restored.load_state_dict(state.state_dict())
    resumed = list(make_train_loader(shards, cfg, start_batch=restored.batches, positions=restored.positions, **common))
    assert [b["index"] for b in resumed] == list(range(resume_at, 9))
    for a, b in zip(full[resume_at:], resumed):
        assert a["keys"] == b["keys"]
        assert torch.equal(a["start"], b["start"]) and torch.equal(a["end"], b["end"]) and torch.equal(a["mask"], b["mask"])
    # Different segments are reseeded: the stream is not one period repeated.
    assert [b["keys"] for b in full[0:4]] != [b["keys"] for b in full[4:8]]


def test_decode_for_training_shapes(toy: Path) -> None:
    import webdataset as wds

    raw = next(iter(wds.WebDataset(resolve_shards(toy, "val"), shardshuffle=False)))
    sample = decode_for_training(raw, 24, None, None)
    assert sample["start"].shape == (24, 24, 3) and sample["start"].dtype == np.uint8
    assert sample["mask"].shape == (24, 24) and sample["mask"].dtype == bool and sample["valid_hw"] == (24, 24)


def test_losses_on_hand_computed_cases() -> None:
    mask = torch.zeros(1, 8, 8, dtype=torch.bool)
    mask[0, :4, :4] = True
    # Area-downsampled target: each 2x2 cell is the fraction of slot pixels.
    assert target_at(mask, 4)[0, 0].tolist() == [[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]
    zero_logits = torch.zeros(1, 1, 4, 4)
    assert math.isclose(float(bce_loss(zero_logits, target_at(mask, 4))), math.log(2), rel_tol=1e-6)
    # sigmoid(0) = 0.5 everywhere: dice = 1 - (2*0.5*4 + 1) / (8 + 4 + 1) = 1 - 5/13
    assert math.isclose(float(dice_loss(zero_logits, target_at(mask, 4))), 1 - 5 / 13, rel_tol=1e-6)
    perfect = (target_at(mask, 4) * 2 - 1) * 50
    out = mask_loss(perfect, mask, image_size=8, resolution="low")
    assert float(out["dice"]) < 1e-6 and float(out["bce"]) < 1e-6
    out_input = mask_loss(zero_logits, mask, image_size=8, resolution="input", dice_weight=2.0, bce_weight=0.5)
    assert math.isclose(float(out_input["loss"]), 2 * (1 - (2 * 0.5 * 16 + 1) / (32 + 16 + 1)) + 0.5 * math.log(2), rel_tol=1e-6)


def test_lr_schedule() -> None:
    assert [lr_lambda(s, 4, 10, "cosine", 0.0) for s in range(4)] == [0.25, 0.5, 0.75, 1.0]
    assert lr_lambda(4, 4, 10, "cosine", 0.0) == 1.0
    assert math.isclose(lr_lambda(7, 4, 10, "cosine", 0.0), 0.5)
    assert math.isclose(lr_lambda(10, 4, 10, "cosine", 0.1), 0.1)
    assert lr_lambda(9, 4, 10, "constant", 0.0) == 1.0


def test_reduced_jpeg_decode_matches_the_full_decode_and_still_catches_bad_jpegs(tmp_path: Path) -> None:
    import webdataset as wds

    from slotnet.triplets import decode_triplet
    from train.data import jpeg_reduction, png_size

    assert [jpeg_reduction(s, 128) for s in (128, 255, 256, 1024, 4096)] == [1, 1, 2, 8, 8]
    folder = write_toy_dataset(tmp_path / "big", splits=("train",), per_shard=2, size=256)
    raws = list(wds.WebDataset(resolve_shards(folder, "train"), shardshuffle=False))
    assert png_size(raws[0]["mask.png"]) == (256, 256)
    fast = decode_for_training(raws[0], 64, None, None)  # 256 px JPEGs decoded at 1/4 scale = 64 px
    reference = decode_triplet(raws[0])
    full_start = cv2.resize(reference.start, (64, 64), interpolation=cv2.INTER_AREA)
    full_mask = cv2.resize(reference.slot_mask.astype(np.uint8), (64, 64), interpolation=cv2.INTER_NEAREST)
    assert np.abs(fast["start"].astype(int) - full_start.astype(int)).mean() < 3.0
    assert (fast["mask"] == full_mask.astype(bool)).all()
    broken = dict(raws[1])
    broken["end.jpg"] = broken["end.jpg"][:10]
    with pytest.raises(SampleError, match="s0_001 field end.jpg"):
        decode_for_training(broken, 64, None, None)


def test_pair_jitter_is_the_one_augmentation_drawn_per_frame() -> None:
    image = np.full((8, 8, 3), 100, np.uint8)
    aug = Augmentation(pair_prob=1.0, pair_gain=0.1, pair_offset=10.0)
    differing = 0
    for seed in range(10):
        out_start, out_end, _ = aug.photometric(image, image.copy(), np.zeros((8, 8), bool), np.random.default_rng(seed))
        # Gain/offset are uniform over a frame (no noise here) ...
        assert len(np.unique(out_start)) == 1 and len(np.unique(out_end)) == 1
        assert 80 <= int(out_start[0, 0, 0]) <= 120 and 80 <= int(out_end[0, 0, 0]) <= 120
        differing += int(out_start[0, 0, 0] != out_end[0, 0, 0])
    assert differing >= 8  # ... and drawn separately for the two frames
    off = Augmentation(pair_prob=0.0, pair_gain=0.1, pair_offset=10.0)
    same_start, same_end, _ = off.photometric(image, image.copy(), np.zeros((8, 8), bool), np.random.default_rng(1))
    assert (same_start == image).all() and (same_end == image).all()
