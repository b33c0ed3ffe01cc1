"""datagen.sources.scene3d: start/end frame pairs from the 3-D renderer, through the datagen pipeline."""
from __future__ import annotations

import json
import tarfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from datagen.sources import SOURCES
from slotnet.config import load_config
from slotnet.errors import SampleError, UserError

ROOT = Path(__file__).resolve().parents[2]
DEFAULTS = ROOT / "datagen" / "defaults.yaml"
TASK = "egg in egg carton"


def source(size: int = 160, *overrides: str) -> object:
    cfg = load_config(DEFAULTS, None, ["source.backend=scene3d", f"source.size={size}", "num_sources=3", *overrides])
    return SOURCES.create("scene3d", cfg)


def loaded_with(override: str, seed: int = 5) -> tuple[Any, Any, Any, Any]:
    """The 128 px sources with ``override`` and without it, and their first item at ``seed``."""
    changed, plain = source(128, override), source(128)
    sid = changed.source_ids(TASK)[0]
    return changed, plain, changed.load(TASK, sid, seed=seed), plain.load(TASK, sid, seed=seed)


def test_a_pair_has_the_slot_empty_in_start_and_filled_in_end() -> None:
    src = source()
    ids = src.source_ids(TASK)
    assert ids == sorted(ids) and len(ids) == 3 and all("." not in i for i in ids)
    image = src.load(TASK, ids[1], seed=7)
    assert image.end_image.shape == (160, 160, 3) and image.end_image.dtype == np.uint8
    assert (image.foreground_alpha == 1).all() and len(image.slots) == 1
    slot = image.slots[0]
    assert slot.start_image is not None and slot.start_image.shape == image.end_image.shape
    # light, camera and sensor noise differ between the frames: no pixel-identical background
    assert (slot.start_image != image.end_image).any(axis=2).mean() > 0.5
    # the object sits in the slot: its END mask covers most of the START slot (the camera moved a little)
    overlap = (slot.slot_mask & slot.object_mask).sum() / slot.slot_mask.sum()
    assert slot.slot_mask.sum() >= 20 and overlap > 0.4
    again = src.load(TASK, ids[1], seed=7)
    assert np.array_equal(again.end_image, image.end_image) and np.array_equal(again.slots[0].start_image, slot.start_image)
    assert image.params["tray"]["kind"] == "cavity"
    assert source().load("cup on coaster", source().source_ids("cup on coaster")[0], seed=3).params["tray"]["kind"] == "seats"


def test_a_foreign_source_id_is_a_sample_error() -> None:
    with pytest.raises(SampleError, match="not a scene3d source"):
        source().load(TASK, "egg_in_egg_carton_0001", seed=0)


def test_auto_keeps_the_procedural_source_and_scene3d_is_named() -> None:
    cfg = load_config(DEFAULTS, None, [])
    assert SOURCES.resolve("auto", cfg, {})[0] == "procedural"
    assert SOURCES.resolve("scene3d", cfg, {})[0] == "scene3d"


def test_build_with_the_scene3d_config_writes_frame_sized_triplets(tmp_path: Path) -> None:
    from datagen.cli import main

    out = tmp_path / "d"
    code = main(["build", "--task", TASK, "--config", str(ROOT / "configs" / "datagen_scene3d.yaml"), "--out", str(out),
                 "num_sources=2", "source.size=128", "canvas.size=128"])
    assert code == 0
    shards = sorted(out.glob("*.tar"))
    assert shards
    with tarfile.open(shards[0]) as tar:
        names = tar.getnames()
        meta = json.loads(tar.extractfile(next(n for n in names if n.endswith(".json"))).read())
    assert any(n.endswith(".start.jpg") for n in names) and any(n.endswith(".mask.png") for n in names)
    assert meta["source_params"]["renderer"] == "scene3d" and meta["style"] == "removal"
    assert meta["transform"]["scale"] == 1.0 and meta["transform"]["rotation_deg"] == 0.0


def test_a_framed_camera_renders_exactly_the_window_of_the_full_frame() -> None:
    """A window at the frame's own pixel size is the sub-array of the full render: start, end and both masks."""
    import dataclasses

    from datagen.scene3d.layout import sample_scene
    from datagen.scene3d.views import demonstration_pair
    from datagen.sources.scene3d import CAMERA_SHIFT_M, CAMERA_TURN_DEG, ONE_VIEW, framed_camera

    spec = sample_scene(11, ONE_VIEW, image_size=(96, 96), tray_kind="cavity")
    full = demonstration_pair(spec, np.random.default_rng(1), CAMERA_TURN_DEG, CAMERA_SHIFT_M)
    ys, xs = np.nonzero(full.slot_mask)
    x0, y0 = (int(np.clip(c.mean() - 24, 0, 48)) for c in (xs, ys))  # a 48 px window around the slot
    camera = framed_camera(spec.human.camera, (float(x0), float(y0), 48.0), 48)
    framed = dataclasses.replace(spec, human=dataclasses.replace(spec.human, camera=camera))
    part = demonstration_pair(framed, np.random.default_rng(1), CAMERA_TURN_DEG, CAMERA_SHIFT_M)
    window = (slice(y0, y0 + 48), slice(x0, x0 + 48))
    assert np.array_equal(part.start.rgb, full.start.rgb[window]) and np.array_equal(part.end.rgb, full.end.rgb[window])
    assert np.array_equal(part.slot_mask, full.slot_mask[window]) and np.array_equal(part.object_mask, full.object_mask[window])
    assert part.slot_mask.any()


def test_the_drawn_window_holds_the_box_at_the_drawn_share() -> None:
    from datagen.sources.scene3d import draw_window

    rng = np.random.default_rng(0)
    for _ in range(50):
        x0, y0, width = draw_window((100.0, 50.0, 160.0, 90.0), (0.3, 0.9), rng)
        assert x0 <= 100.0 and y0 <= 50.0 and x0 + width >= 160.0 and y0 + width >= 90.0
        assert 0.3 - 1e-9 <= 60.0 * 40.0 / width**2 <= 0.9 + 1e-9
    _, _, width = draw_window((0.0, 0.0, 100.0, 10.0), (0.9, 0.9), rng)  # too long for 90 %: the window is its long side
    assert width == 100.0


def test_scene3d_fill_zooms_in_on_the_tray_with_the_masks_aligned() -> None:
    _, _, a, b = loaded_with("source.scene3d_fill=[0.6,0.6]")  # framed, whole
    assert a.params["framing"] is not None and b.params["framing"] is None
    slot = a.slots[0]
    assert slot.slot_mask.sum() > 2 * b.slots[0].slot_mask.sum()  # the same slot, seen larger
    assert (slot.slot_mask & slot.object_mask).sum() / slot.slot_mask.sum() > 0.4  # START slot under the END object
    assert slot.start_image.shape == a.end_image.shape == (128, 128, 3)
    with pytest.raises(UserError, match=r"source\.scene3d_fill must be"):
        SOURCES.create("scene3d", load_config(DEFAULTS, None, ["source.backend=scene3d", "source.scene3d_fill=[0.9,0.2]"]))


def test_scene3d_start_in_slot_starts_the_object_in_another_empty_slot() -> None:
    from datagen.scene3d.layout import sample_scene
    from datagen.sources.scene3d import ONE_VIEW

    moved, table, a, b = loaded_with("source.scene3d_start_in_slot=1.0")
    assert b.params["start_place"] == "table" and a.params["start_place"].startswith("slot ")
    slot = int(a.params["start_place"].split()[1])
    assert slot != a.slots[0].slot_id and slot not in a.params["occupied_slots"]
    assert np.array_equal(a.end_image, b.end_image)  # END is the same frame: only where the object starts differs
    assert not np.array_equal(a.slots[0].start_image, b.slots[0].start_image)
    spec = sample_scene(5, ONE_VIEW, image_size=(128, 128), tray_kind="cavity")
    started, chosen = moved.started_in_slot(spec, 5)
    assert chosen == slot and np.allclose(started.human.object_pose, spec.placed_pose(spec.human, slot))
    assert table.started_in_slot(spec, 5) == (spec, None)  # share 0: the scene as drawn
