"""The build pipeline in-process on a tiny synthetic source (discs as slots) with exact expectations:
mask transfer through the recorded transform, start/end agreement, determinism, resume, splits,
skip-and-count, refusal of another config."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, ClassVar

import cv2
import numpy as np
import pytest

from datagen import canvas
from datagen.outpaint import OUTPAINT
from datagen.pipeline import assign_splits, build
from datagen.pipeline.workers import choose_slots
from datagen.sources import SOURCES
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.config import load_config
from slotnet.errors import SampleError, UserError
from slotnet.shardio import iter_tar_samples
from slotnet.triplets import decode_triplet
from tests.helpers.paths import DATAGEN_DEFAULTS

DEFAULTS = DATAGEN_DEFAULTS
TASK = "egg in egg carton"
CROP_H, CROP_W = 60, 84
SLOT_CENTRES = ((20, 30), (42, 30), (64, 30))
SLOT_R, OBJECT_R = 9, 6


def disc(cx: int, cy: int, r: int) -> np.ndarray:
    yy, xx = np.mgrid[:CROP_H, :CROP_W]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


class DiscSource:
    """Object-centric image: a tray (alpha 1) with 3 dark disc slots; slots 0 and 2 hold a bright object.

    Source ids listed in ``FAIL`` raise SampleError (a source that fails to render)."""

    name: ClassVar[str] = "discs"
    priority: ClassVar[int] = 0
    auto: ClassVar[bool] = False
    oracle: ClassVar[bool] = True
    FAIL: ClassVar[set[str]] = set()
    LOADS: ClassVar[list[str]] = []

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "test source"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg

    def source_ids(self, task: str) -> list[str]:
        return [f"{i:04d}" for i in range(self.cfg.num_sources)]

    def load(self, task: str, source_id: str, seed: int) -> ObjectCentricImage:
        DiscSource.LOADS.append(source_id)
        if source_id in self.FAIL:
            raise SampleError(f"source {source_id}: cannot render (test)")
        rng = np.random.default_rng(seed)
        tray = np.array(rng.integers(120, 200, size=3), dtype=np.uint8)
        empty = np.empty((CROP_H, CROP_W, 3), np.uint8)
        empty[:] = tray
        alpha = np.zeros((CROP_H, CROP_W), np.float32)
        alpha[8:52, 6:78] = 1.0
        slot_masks = [disc(x, y, SLOT_R) for x, y in SLOT_CENTRES]
        for m in slot_masks:
            empty[m] = (40, 40, 40)
        filled = (0, 2)
        end = empty.copy()
        object_masks = {}
        for i in filled:
            x, y = SLOT_CENTRES[i]
            object_masks[i] = disc(x, y, OBJECT_R)
            end[object_masks[i]] = (250, 240, 200)
        slots = []
        for i in filled:
            start = end.copy()
            start[object_masks[i]] = empty[object_masks[i]]
            slots.append(SlotAnnotation(i, slot_masks[i], object_masks[i], start, "egg"))
        return ObjectCentricImage(source_id, task, end, alpha, slots, {"tray": tray.tolist()})


class FlatOutpaint:
    """Background = a seeded vertical gradient (deterministic, cheap)."""

    name: ClassVar[str] = "flat"
    priority: ClassVar[int] = 0
    auto: ClassVar[bool] = False

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "test outpainter"

    def __init__(self, cfg: Any) -> None:
        pass

    def outpaint(self, canvas_end: np.ndarray, canvas_alpha: np.ndarray, prompt: dict, seed: int) -> tuple[np.ndarray, dict]:
        rng = np.random.default_rng(seed)
        size = canvas_end.shape[0]
        top, bottom = rng.integers(0, 256, size=(2, 3))
        ramp = np.linspace(0.0, 1.0, size)[:, None, None]
        bg = (top * (1 - ramp) + bottom * ramp).astype(np.uint8)
        return np.ascontiguousarray(np.broadcast_to(bg, (size, size, 3))), {"backend": "flat", "model": None}

    BATCHES: ClassVar[list[int]] = []

    def outpaint_batch(self, units: list) -> list[tuple[np.ndarray, dict]]:
        FlatOutpaint.BATCHES.append(len(units))
        return [self.outpaint(*unit) for unit in units]


BACKEND = DiscSource  # importable as a source module


@pytest.fixture(autouse=True)
def _register(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys
    import types

    sources_mod = types.ModuleType("datagen_test_discs")
    sources_mod.__dict__["BACKEND"] = DiscSource
    outpaint_mod = types.ModuleType("datagen_test_flat")
    outpaint_mod.__dict__["BACKEND"] = FlatOutpaint
    monkeypatch.setitem(sys.modules, "datagen_test_discs", sources_mod)
    monkeypatch.setitem(sys.modules, "datagen_test_flat", outpaint_mod)
    monkeypatch.setitem(SOURCES.modules, "discs", "datagen_test_discs")
    monkeypatch.setitem(OUTPAINT.modules, "flat", "datagen_test_flat")
    monkeypatch.delenv("RANK", raising=False)
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    DiscSource.FAIL = set()
    DiscSource.LOADS = []


# removal style, no scene light, clutter or camera effects: START equals END outside the change;
# and a placement scale that keeps the discs several px wide on a 96 px canvas
PLAIN = ("canvas.scale=[0.3,0.6]", "canvas.video_fraction=0", "canvas.photometric_jitter=false", "canvas.light_gradient=0",
         "canvas.shadow_prob=0", "canvas.glare_prob=0", "canvas.defocus_prob=0", "canvas.motion_blur_prob=0",
         "canvas.clutter_copies=[0,0]", "canvas.clutter_placements=[0,0]")


def make_cfg(*extra: str):
    return load_config(DEFAULTS, None, [
        "source.backend=discs", "outpaint.backend=flat", "canvas.size=96", "num_sources=5", "per_slot=2",
        "shards.max_samples=6", "splits.val=0.2", "splits.test=0.2", *PLAIN, *extra,
    ])


def run_build(out: Path, *extra: str, **kw: Any):
    return build(make_cfg(*extra), [TASK], out, log=lambda m: None, progress=False, **kw)


def folder_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}


def samples(out: Path) -> list[dict[str, Any]]:
    """The samples of a build, without ``__url__`` (the shard path), so two folders compare equal."""
    manifest = json.loads((out / "manifest.json").read_text())
    return [{k: v for k, v in s.items() if k != "__url__"}
            for shard in manifest["shards"] for s in iter_tar_samples(out / shard["name"])]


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


def test_outpaint_batches_follow_batch_size_and_do_not_change_the_samples(tmp_path: Path) -> None:
    FlatOutpaint.BATCHES = []
    run_build(tmp_path / "one", "per_slot=3", "num_sources=2")
    assert FlatOutpaint.BATCHES == []  # batch_size 1: plain outpaint() calls
    run_build(tmp_path / "two", "per_slot=3", "num_sources=2", "outpaint.batch_size=2")
    # 2 sources x 2 filled slots x 3 augmentations: groups of 2 + 1 (a group of one calls outpaint())
    assert FlatOutpaint.BATCHES == [2, 2, 2, 2]
    one = {k: v for k, v in ((s["__key__"], s) for s in samples(tmp_path / "one"))}
    two = {k: v for k, v in ((s["__key__"], s) for s in samples(tmp_path / "two"))}
    assert one == two


def test_template_prompt_uses_the_task_names_and_is_seeded() -> None:
    from datagen.prompts.template import TemplatePrompts

    gen = TemplatePrompts(make_cfg())
    a, b, c = gen.generate(TASK, 1), gen.generate(TASK, 1), gen.generate(TASK, 2)
    assert list(a.prompt) == ["top", "bottom", "style", "objects", "background"]
    assert a.prompt["top"] == "egg" and a.prompt["bottom"] == "egg carton"
    assert "egg" in a.prompt["objects"] and "egg carton" in a.prompt["objects"]
    assert a.prompt == b.prompt and a.prompt != c.prompt
    assert gen.generate("cup on saucer", 1).prompt["bottom"] == "saucer"


class StickOutSource(DiscSource):
    """Slot 0's object is tall: in END it also covers a bar above the tray (outside the tray's alpha).
    Its START (object removed) has the tray's alpha only, so the bar must become background."""

    name: ClassVar[str] = "stickout"
    BAR = (slice(0, 8), slice(24, 36))  # rows, cols of the part above the tray

    def load(self, task: str, source_id: str, seed: int) -> ObjectCentricImage:
        image = super().load(task, source_id, seed)
        end = image.end_image.copy()
        end[self.BAR] = (255, 0, 0)
        alpha = image.foreground_alpha.copy()
        alpha[self.BAR] = 1.0
        slots = []
        for slot in image.slots:
            start = slot.start_image.copy()
            if slot.slot_id == 0:
                start_alpha = image.foreground_alpha.copy()  # the bar is gone with the object
            else:
                start[self.BAR] = (255, 0, 0)  # another slot emptied: the tall object stays
                start_alpha = None
            slots.append(SlotAnnotation(slot.slot_id, slot.slot_mask, slot.object_mask, start, "egg", start_alpha))
        return ObjectCentricImage(source_id, task, end, alpha, slots, image.params)


class PastingOutpaint(FlatOutpaint):
    """Like the SDXL outpainter: returns the background with the kept foreground pasted back."""

    name: ClassVar[str] = "pasting"

    def outpaint(self, canvas_end: np.ndarray, canvas_alpha: np.ndarray, prompt: dict, seed: int) -> tuple[np.ndarray, dict]:
        background, info = super().outpaint(canvas_end, canvas_alpha, prompt, seed)
        a = canvas_alpha[..., None]
        return (background * (1 - a) + canvas_end * a).round().astype(np.uint8), info


def test_an_object_sticking_out_is_background_in_start_with_a_full_image_outpainter(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys
    import types

    from datagen.pipeline import compose

    for mod_name, cls, registry, name in (("datagen_test_stick", StickOutSource, SOURCES, "stickout"),
                                          ("datagen_test_paste", PastingOutpaint, OUTPAINT, "pasting")):
        module = types.ModuleType(mod_name)
        module.__dict__["BACKEND"] = cls
        monkeypatch.setitem(sys.modules, mod_name, module)
        monkeypatch.setitem(registry.modules, name, mod_name)
    captured = []

    def capture(key: str, start: np.ndarray, end: np.ndarray, slot_mask: np.ndarray, object_mask: np.ndarray, meta: dict,
                jpeg_quality: int = 95, **encoded: bytes | None) -> dict[str, Any]:
        captured.append((meta["slot_id"], start, end))
        return {"__key__": key, "start.jpg": b"s", "end.jpg": b"e", "mask.png": b"m", "objmask.png": b"o", "json": b"{}"}

    monkeypatch.setattr(compose, "encode_triplet", capture)
    run_build(tmp_path / "out", "num_sources=2", "source.backend=stickout", "outpaint.backend=pasting",
              "canvas.rotation_deg=0")

    def red(image: np.ndarray) -> np.ndarray:
        return (image[..., 0] > 200) & (image[..., 1] < 60) & (image[..., 2] < 60)

    assert {slot_id for slot_id, _, _ in captured} == {0, 2}
    for slot_id, start, end in captured:
        assert red(end).sum() > 4  # the tall object is in every END
        if slot_id == 0:
            assert red(start).sum() == 0  # removed with its object: background, no ghost
        else:
            assert red(start).sum() == red(end).sum()


def test_removal_batches_follow_batch_size_and_do_not_change_the_samples(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys
    import types

    from datagen.removal import REMOVAL
    from datagen.removal.opencv import OpenCVRemoval

    class BatchedOpenCV(OpenCVRemoval):
        name: ClassVar[str] = "batched"
        BATCHES: ClassVar[list[int]] = []

        def remove_batch(self, units: list) -> list:
            BatchedOpenCV.BATCHES.append(len(units))
            return [self.remove(*unit) for unit in units]

    module = types.ModuleType("datagen_test_batched_removal")
    module.__dict__["BACKEND"] = BatchedOpenCV
    monkeypatch.setitem(sys.modules, "datagen_test_batched_removal", module)
    monkeypatch.setitem(REMOVAL.modules, "batched", "datagen_test_batched_removal")
    run_build(tmp_path / "one", "num_sources=2", "removal.backend=batched")
    assert BatchedOpenCV.BATCHES == []  # batch_size 1: plain remove() calls
    run_build(tmp_path / "two", "num_sources=2", "removal.backend=batched", "removal.batch_size=4")
    assert BatchedOpenCV.BATCHES == [2, 2]  # both filled slots of each source in one call
    one = {s["__key__"]: s for s in samples(tmp_path / "one")}
    two = {s["__key__"]: s for s in samples(tmp_path / "two")}
    assert one == two and len(one) == 8


def test_a_rank_other_than_0_waits_for_the_claim_of_rank_0_at_most_ranks_timeout_s(tmp_path: Path) -> None:
    import time

    t0 = time.monotonic()
    with pytest.raises(UserError, match=r"rank 1: rank 0 did not claim .* within 1 s"):
        run_build(tmp_path / "out", "ranks.timeout_s=1", rank_world=(1, 2))
    assert time.monotonic() - t0 < 30


def test_optional_backend_methods_are_found_by_their_protocols() -> None:
    from datagen.outpaint.procedural import ProceduralOutpaint
    from datagen.removal.opencv import OpenCVRemoval
    from datagen.stage_types import BackgroundPainter, BatchOutpainter, BatchRemoval

    flat = FlatOutpaint(None)
    assert isinstance(flat, BatchOutpainter) and not isinstance(flat, BackgroundPainter)
    painter = ProceduralOutpaint(make_cfg())
    assert isinstance(painter, BackgroundPainter)
    assert not isinstance(OpenCVRemoval(make_cfg()), BatchRemoval)


def test_slots_per_source_keeps_a_seeded_subset_of_each_sources_slots(tmp_path: Path) -> None:
    run_build(tmp_path / "all")
    full = [decode_triplet(s).meta for s in samples(tmp_path / "all")]
    run_build(tmp_path / "one", "slots_per_source=1")
    one = [decode_triplet(s).meta for s in samples(tmp_path / "one")]
    per_source: dict[str, set[int]] = {}
    for meta in one:
        per_source.setdefault(meta["source_id"], set()).add(meta["slot_id"])
    assert len(one) == len(full) // 2 and all(len(ids) == 1 for ids in per_source.values())
    chosen = {sid: next(iter(ids)) for sid, ids in per_source.items()}
    assert len(set(chosen.values())) > 1  # a choice per source, not always the first slot
    # the kept triplets are byte for byte those of the full build (the choice changes nothing else)
    by_key = {s["__key__"]: s for s in samples(tmp_path / "all")}
    assert all(by_key[s["__key__"]] == s for s in samples(tmp_path / "one"))
    run_build(tmp_path / "again", "slots_per_source=1")
    assert folder_bytes(tmp_path / "one") == folder_bytes(tmp_path / "again")
    assert choose_slots([1, 2, 3], None, 0) == [1, 2, 3] and choose_slots([1, 2, 3], 5, 0) == [1, 2, 3]
