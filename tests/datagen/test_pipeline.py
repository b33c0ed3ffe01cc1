"""The build pipeline in-process on a tiny synthetic source (discs as slots) with exact expectations:
mask transfer through the recorded transform, start/end agreement, determinism, resume, splits,
skip-and-count, refusal of another config. Batches, protocols and slot choice: test_pipeline_stages."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from datagen import canvas
from datagen.pipeline import assign_splits
from slotnet.errors import UserError
from slotnet.triplets import decode_triplet
from tests.helpers.disc_build import (
    CROP_H,
    CROP_W,
    TASK,
    DiscSource,
    folder_bytes,
    make_cfg,
    run_build,
    samples,
)

pytestmark = pytest.mark.usefixtures("disc_backends")

@pytest.mark.parametrize("placement", [(), ("canvas.fill=[0.4,0.7]",)], ids=["scale", "fill"])
def test_build_gives_exact_masks_and_start_end_agree_outside_the_change(tmp_path: Path, placement: tuple[str, ...]) -> None:
    result = run_build(tmp_path / "out", *placement)
    manifest = result.manifest
    assert manifest is not None
    # 5 sources x 2 filled slots x 2 augmentations
    assert manifest["triplets"] == 20 and manifest["skipped_count"] == 0
    assert manifest["splits"]["train"]["sources"] == 3 and manifest["splits"]["val"]["sources"] == 1
    assert manifest["backends"]["removal"]["name"] == "oracle"  # auto picks oracle for an oracle source
    assert all(s["count"] <= 6 for s in manifest["shards"])
    all_samples = samples(tmp_path / "out")
    assert len(all_samples) == 20
    source = DiscSource(make_cfg())
    for raw in all_samples:
        assert set(raw) == {"__key__", "start.jpg", "end.jpg", "mask.png", "objmask.png", "json"}
        assert "." not in raw["__key__"]
        trip = decode_triplet(raw)
        assert trip.start.shape == (96, 96, 3) and trip.slot_mask.shape == (96, 96)
        meta = trip.meta
        t = meta["transform"]
        assert ("fill" in t) == bool(placement) and (not placement or 0.4 <= t["fill"] <= 0.7)
        # the slot mask is EXACTLY the source slot mask warped (nearest) by the recorded transform
        image = source.load(meta["task"], meta["source_id"], 0)
        slot = next(s for s in image.slots if s.slot_id == meta["slot_id"])
        matrix = np.array(t["matrix"])
        roi = tuple(t["roi"])
        warped_slot, warped_obj = canvas.warp_masks([slot.slot_mask, slot.object_mask], matrix, roi)
        np.testing.assert_array_equal(trip.slot_mask, canvas.full_mask(warped_slot, roi, 96))
        np.testing.assert_array_equal(trip.object_mask, canvas.full_mask(warped_obj, roi, 96))
        assert trip.slot_mask.any() and trip.object_mask.any()
        assert (trip.object_mask <= trip.slot_mask).all()  # the object sits inside its slot
        # start and end agree outside the dilated union of slot and object masks: EXACTLY, even
        # after JPEG, outside the 16x16 JPEG blocks (MCUs) the union touches (+2 px chroma upsampling)
        union = cv2.dilate((trip.slot_mask | trip.object_mask).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
        blocks = union.reshape(6, 16, 6, 16).any(axis=(1, 3))
        touched = cv2.dilate(np.kron(blocks, np.ones((16, 16))).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        np.testing.assert_array_equal(trip.start[~touched], trip.end[~touched])
        # and inside the object the start shows the empty slot (dark), the end the bright object
        inner = cv2.erode(trip.object_mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        assert trip.end[inner].mean() > 180 and trip.start[inner].mean() < 90
        assert meta["seed"] and set(meta["prompt"]) == {"top", "bottom", "style", "objects", "background"}
        assert meta["backends"] == {"source": "discs", "removal": "oracle", "prompts": "template", "outpaint": "flat"}


def test_uncompressed_start_equals_end_exactly_outside_the_change(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Before JPEG, the composite is pixel-identical outside the changed region."""
    from datagen.pipeline import compose

    captured = []

    def capture(key: str, start: np.ndarray, end: np.ndarray, slot_mask: np.ndarray, object_mask: np.ndarray, meta: dict,
                jpeg_quality: int = 95, **encoded: bytes | None) -> dict[str, Any]:
        captured.append((start, end, slot_mask, object_mask))
        return {"__key__": key, "start.jpg": b"s", "end.jpg": b"e", "mask.png": b"m", "objmask.png": b"o", "json": b"{}"}

    monkeypatch.setattr(compose, "encode_triplet", capture)
    run_build(tmp_path / "out", "num_sources=2")
    assert len(captured) == 8
    for start, end, _slot_mask, object_mask in captured:
        grown = cv2.dilate(object_mask.astype(np.uint8), np.ones((11, 11), np.uint8)) > 0
        assert np.array_equal(start[~grown], end[~grown])
        assert not np.array_equal(start[object_mask], end[object_mask])


def test_same_config_gives_byte_identical_shards_and_each_source_is_rendered_once(tmp_path: Path) -> None:
    run_build(tmp_path / "a")
    loads_first = list(DiscSource.LOADS)
    run_build(tmp_path / "b")
    a, b = folder_bytes(tmp_path / "a"), folder_bytes(tmp_path / "b")
    assert a.keys() == b.keys() and a == b
    # exactly one render per source (not per slot or augmentation; the shard-packing probe is reused)
    assert sorted(loads_first) == [f"{i:04d}" for i in range(5)]
    run_build(tmp_path / "c", "seed=1")
    c = folder_bytes(tmp_path / "c")
    assert c["manifest.json"] != a["manifest.json"]
    assert any(c[n] != a[n] for n in a if n.endswith(".tar") and n in c)


def test_resume_keeps_complete_shards_and_redoes_the_rest(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_build(out)
    reference = folder_bytes(out)
    tars = sorted(n for n in reference if n.endswith(".tar"))
    assert len(tars) >= 3
    (out / tars[0]).unlink()  # missing shard
    (out / tars[1]).write_bytes(reference[tars[1]][:1000])  # truncated shard
    (out / "manifest.json").unlink()
    (out / (tars[2] + ".0123456789ab.tmp")).write_bytes(b"partial")  # leftover temporary (slotnet.fsutil's name)
    (out / (tars[2] + ".tmp")).write_bytes(b"partial")  # and one of the older writer's name
    mtime_kept = (out / tars[-1]).stat().st_mtime_ns
    DiscSource.LOADS = []
    result = run_build(out)
    assert folder_bytes(out) == reference
    assert not (out / (tars[2] + ".tmp")).exists() and not (out / (tars[2] + ".0123456789ab.tmp")).exists()
    assert (out / tars[-1]).stat().st_mtime_ns == mtime_kept  # a complete shard was not rewritten
    assert result.kept_shards == len(tars) - 2 and result.written_shards == 2


def test_a_different_config_is_refused_unless_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_build(out)
    before = folder_bytes(out)
    with pytest.raises(UserError, match="different config"):
        run_build(out, "per_slot=3")
    assert folder_bytes(out) == before  # nothing lost
    (out / "notes.txt").write_text("mine")
    result = run_build(out, "per_slot=3", overwrite=True)
    assert result.manifest is not None and result.manifest["triplets"] == 30
    assert (out / "notes.txt").read_text() == "mine"  # only datagen's own files are replaced
    # workers does not change the output, so it is not part of the identity
    run_build(out, "per_slot=3", "workers=2", rank_world=(0, 1))


def test_a_failing_source_is_skipped_and_counted(tmp_path: Path) -> None:
    DiscSource.FAIL = {"0003"}
    result = run_build(tmp_path / "out")
    manifest = result.manifest
    assert manifest is not None
    assert manifest["triplets"] == 16 and manifest["skipped_count"] == 1
    item = manifest["skipped"][0]
    assert item["source_id"] == "0003" and item["stage"] == "source" and "cannot render" in item["reason"]
    assert manifest["skipped_by_stage"] == {"source": 1}
    keys = [s["__key__"] for s in samples(tmp_path / "out")]
    assert len(keys) == 16 and not any("_0003_" in k for k in keys)


def test_splits_are_by_source_deterministic_and_disjoint() -> None:
    ids = [f"{i:04d}" for i in range(40)]
    a = assign_splits(TASK, ids, 0.1, 0.2)
    assert a == assign_splits(TASK, list(reversed(ids)), 0.1, 0.2)
    counts = {s: sum(1 for v in a.values() if v == s) for s in ("train", "val", "test")}
    assert counts == {"train": 28, "val": 4, "test": 8}
    # adding sources never moves an existing source from test/val into train order-wise: hash based
    assert assign_splits(TASK, ids[:4], 0.1, 0.1) == {i: "train" for i in ids[:4]}


def test_ranks_split_the_shards_and_their_union_is_the_one_process_build(tmp_path: Path) -> None:
    """Two ranks as two threads of this process (rank 0 claims the folder and merges the manifest)."""
    import threading

    run_build(tmp_path / "one")
    two = tmp_path / "two"
    results: dict[str, Any] = {}

    def rank1() -> None:
        results["r1"] = run_build(two, rank_world=(1, 2))

    thread = threading.Thread(target=rank1)
    thread.start()
    r0 = run_build(two, rank_world=(0, 2))
    thread.join(timeout=60)
    r1 = results["r1"]
    assert r1.manifest is None and r1.written > 0 and r0.written > 0
    assert r0.manifest is not None and r0.manifest["world_size"] == 2
    names = [s["name"] for s in r0.manifest["shards"]]
    assert {n.split("-")[1] for n in names} == {"000", "001"}

    def by_key(out: Path) -> dict[str, dict]:
        return {s["__key__"]: s for s in samples(out)}

    assert by_key(tmp_path / "one") == by_key(two)


def test_prompt_variants_and_granularity(tmp_path: Path) -> None:
    run_build(tmp_path / "task", "per_slot=3", "prompts.variants=2", "prompts.granularity=task")
    metas = [json.loads(s["json"]) for s in samples(tmp_path / "task")]
    by_variant: dict[int, set[str]] = {}
    for m in metas:
        assert m["prompt_info"]["variant"] == m["aug_index"] % 2
        by_variant.setdefault(m["aug_index"] % 2, set()).add(json.dumps(m["prompt"], sort_keys=True))
    # one prompt per (task, variant): every source shares it; the two variants differ
    assert all(len(v) == 1 for v in by_variant.values()) and by_variant[0] != by_variant[1]
    run_build(tmp_path / "source", "per_slot=1", "prompts.variants=1", "prompts.granularity=source")
    per_source = {}
    for m in (json.loads(s["json"]) for s in samples(tmp_path / "source")):
        per_source.setdefault(m["source_id"], set()).add(json.dumps(m["prompt"], sort_keys=True))
    assert all(len(v) == 1 for v in per_source.values()) and len(set.union(*per_source.values())) > 1


def test_pick_object_in_start_and_photometric_jitter_are_off_in_the_plain_config_and_work_when_on(tmp_path: Path) -> None:
    small = "canvas.scale=[0.3,0.4]"  # leaves table area for the extra object
    run_build(tmp_path / "plain", "num_sources=2", small)
    plain = [decode_triplet(s) for s in samples(tmp_path / "plain")]
    assert all(t.meta["style"] == "removal" and "pick_object_in_start" not in t.meta for t in plain)
    assert all("photometric_jitter" not in t.meta["camera"]["start"] for t in plain)
    table_only = ("canvas.video_where.placement=0", "canvas.video_where.other_slot=0", "canvas.video_where.frame_edge=0")
    run_build(tmp_path / "pick", "num_sources=2", "canvas.video_fraction=1.0", small, *table_only)
    placed = 0
    for trip, ref in zip((decode_triplet(s) for s in samples(tmp_path / "pick")), plain, strict=True):
        info = trip.meta["pick_object_in_start"]
        np.testing.assert_array_equal(trip.slot_mask, ref.slot_mask)  # same transform, same slot
        np.testing.assert_array_equal(trip.end, ref.end)  # only START gets the extra object
        assert trip.meta["style"] == ("video" if info["placed"] else "removal")
        if info["placed"]:
            placed += 1
            x0, y0, x1, y1 = info["roi"]
            patch_diff = np.abs(trip.start[y0:y1, x0:x1].astype(int) - trip.end[y0:y1, x0:x1]).max(axis=2)
            assert patch_diff.mean() > 10
            # it lies on the free table: nowhere over the placed tray (its alpha warped by the transform)
            t = trip.meta["transform"]
            tray = np.zeros((CROP_H, CROP_W), np.float32)
            tray[8:52, 6:78] = 1.0
            over_tray = canvas.warp_alpha(tray, np.array(t["matrix"]), (0, 0, 96, 96))[y0:y1, x0:x1] > 0
            assert not (over_tray & (patch_diff > 40)).any()
    assert placed >= len(plain) // 2
    run_build(tmp_path / "jitter", "num_sources=2", "canvas.photometric_jitter=true", small)
    for trip, ref in zip((decode_triplet(s) for s in samples(tmp_path / "jitter")), plain, strict=True):
        np.testing.assert_array_equal(trip.slot_mask, ref.slot_mask)
        far = ~(cv2.dilate((trip.slot_mask | trip.object_mask).astype(np.uint8), np.ones((25, 25), np.uint8)) > 0)
        for frame in ("start", "end"):  # both frames differ a bit everywhere from the clean render
            jit = trip.meta["camera"][frame]["photometric_jitter"]
            assert 0.9 <= jit["gain"] <= 1.1 and 60 <= jit["jpeg_quality"] <= 95
            assert np.abs(getattr(trip, frame)[far].astype(int) - getattr(ref, frame)[far]).mean() > 0.5


def test_opencv_removal_inpaints_only_the_dilated_object(tmp_path: Path) -> None:
    from datagen.removal.opencv import OpenCVRemoval
    from slotnet.imageio import dilate_mask as dilate

    cfg = make_cfg("removal.dilate_px=3")
    image = DiscSource(cfg).load(TASK, "0000", 0)
    slot = image.slots[0]
    result = OpenCVRemoval(cfg).remove(image, slot, {}, 0)
    hole = dilate(slot.object_mask, 3)
    np.testing.assert_array_equal(result.start_image[~hole], image.end_image[~hole])
    inner = cv2.erode(slot.object_mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    # the bright object is gone: the hole is filled from its dark-slot / tray surroundings
    assert result.start_image[inner].mean() < image.end_image[inner].mean() - 60
    # and with removal.backend=opencv a whole build runs (sources with no oracle use it via auto)
    out = run_build(tmp_path / "cv", "removal.backend=opencv", "num_sources=2").manifest
    assert out is not None and out["backends"]["removal"]["name"] == "opencv" and out["triplets"] == 8
