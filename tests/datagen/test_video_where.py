"""Video-style START locations (``canvas.video_where``): on the placement object, in another slot,
at the frame edge; the draw order and the fallbacks (config checks: tests/datagen/test_randomize.py)."""
from __future__ import annotations

import collections

import numpy as np
import pytest

from datagen import canvas
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.seeding import derive_seed
from tests.helpers.arrays import box_mask
from tests.helpers.canvas import apply_style as _apply_style
from tests.helpers.canvas import sample_transform as _sample_transform

SIZE = 160
PLAIN = {"video_fraction": 1.0, "photometric_jitter": False, "light_gradient": 0.0, "shadow_prob": 0.0, "glare_prob": 0.0,
         "defocus_prob": 0.0, "motion_blur_prob": 0.0, "clutter_copies": [0, 0], "clutter_placements": [0, 0]}
YELLOW, BLUE, HOLE = (250, 230, 40), (40, 60, 250), (30, 30, 30)


def _two_slot_source() -> tuple[ObjectCentricImage, SlotAnnotation, SlotAnnotation]:
    """A 40 x 80 grey tray with two filled slots: a yellow object at x=16 (slot 0), a blue one at x=64 (slot 1)."""
    end = np.full((40, 80, 3), 140, np.uint8)
    alpha = np.zeros((40, 80), np.float32)
    alpha[2:38, 2:78] = 1.0
    yy, xx = np.mgrid[:40, :80]
    slots = []
    starts = []
    for cx, colour in ((16, YELLOW), (64, BLUE)):
        slot_mask = (xx - cx) ** 2 + (yy - 20) ** 2 <= 81
        object_mask = (xx - cx) ** 2 + (yy - 20) ** 2 <= 36
        end[slot_mask] = HOLE
        end[object_mask] = colour
        slots.append((slot_mask, object_mask))
    for _, object_mask in slots:
        start = end.copy()
        start[object_mask] = HOLE
        starts.append(start)
    annotations = [SlotAnnotation(i, m[0], m[1], starts[i], "block", start_alpha=alpha.copy()) for i, m in enumerate(slots)]
    image = ObjectCentricImage("s_0000", "block in tray", end, alpha, annotations)
    return image, annotations[0], annotations[1]


def _composite(image: ObjectCentricImage, slot: SlotAnnotation, seed: int) -> tuple:
    t = _sample_transform(image.size, {"size": SIZE, "scale": [0.45, 0.5], "rotation_deg": 0.0, "margin": 0.02},
                            np.random.default_rng(seed))
    alpha_roi = canvas.warp_alpha(image.foreground_alpha, t.matrix, t.roi)
    x0, y0, x1, y1 = t.roi
    frames = []
    for crop in (slot.start_image, image.end_image):
        frame = np.full((SIZE, SIZE, 3), 90, np.uint8)
        frame[y0:y1, x0:x1] = canvas.blend(canvas.warp_image(crop, t.matrix, t.roi), frame[y0:y1, x0:x1], alpha_roi)
        frames.append(frame)
    return frames[0], frames[1], t, alpha_roi


def _only(where: str) -> dict:
    return dict(PLAIN, video_where={name: float(name == where) for name in canvas.VIDEO_WHERE})


def _canvas(mask: np.ndarray, t: canvas.CanvasTransform) -> np.ndarray:
    (patch,) = canvas.warp_masks([mask], t.matrix, t.roi)
    return canvas.full_mask(patch, t.roi, SIZE)


def test_other_slot_empties_the_partner_slot_in_end_only() -> None:
    image, target, partner = _two_slot_source()
    for seed in range(5):
        start, end, t, alpha_roi = _composite(image, target, seed)
        clean_start, clean_end = start.copy(), end.copy()
        start, end, extras = _apply_style(start, end, image, target, t, alpha_roi, seed, _only("other_slot"))
        info = extras["pick_object_in_start"]
        assert extras["style"] == "video" and info["where"] == "other_slot" and info["from_slot_id"] == 1
        assert np.array_equal(start, clean_start)  # START already shows the partner slot filled
        changed = np.any(end != clean_end, axis=2)
        assert changed.any() and not changed[~box_mask(SIZE, info["roi"])].any()
        # END now shows the partner slot empty (its true start pixels) and the target still filled
        yy, xx = np.mgrid[:40, :80]
        partner_core = _canvas((xx - 64) ** 2 + (yy - 20) ** 2 <= 16, t)  # inside the blue object, off its bilinear rim
        blue = (end[..., 2] > 200) & (end[..., 0] < 100)
        assert blue[partner_core].mean() < 0.05 and (clean_end[..., 2] > 200)[partner_core].mean() > 0.9
        assert np.abs(end[partner_core].astype(int) - HOLE).max() <= 2
        assert np.array_equal(end[_canvas(target.slot_mask, t)], clean_end[_canvas(target.slot_mask, t)])


def test_other_slot_falls_back_when_there_is_no_partner() -> None:
    image, target, _ = _two_slot_source()
    single = ObjectCentricImage(image.source_id, image.task, image.end_image, image.foreground_alpha, [target])
    start, end, t, alpha_roi = _composite(single, target, 0)
    clean_end = end.copy()
    weights = dict(PLAIN, video_where={"other_slot": 1.0, "table": 0.5, "placement": 0.0, "frame_edge": 0.0})
    _, end, extras = _apply_style(start, end, single, target, t, alpha_roi, 0, weights)
    info = extras["pick_object_in_start"]
    assert info["where"] == "table" and info["fallback_from"] == ["other_slot"] and np.array_equal(end, clean_end)


@pytest.mark.parametrize("where", ["placement", "frame_edge"])
def test_the_object_lies_away_from_the_target_slot_and_end_is_untouched(where: str) -> None:
    image, target, _ = _two_slot_source()
    placed = 0
    for seed in range(8):
        start, end, t, alpha_roi = _composite(image, target, seed)
        clean_start, clean_end = start.copy(), end.copy()
        start, end, extras = _apply_style(start, end, image, target, t, alpha_roi, seed, _only(where))
        info = extras["pick_object_in_start"]
        if not info["placed"]:
            continue
        placed += 1
        assert info["where"] == where and np.array_equal(end, clean_end)
        changed = np.any(start != clean_start, axis=2)
        assert changed.any() and not changed[~box_mask(SIZE, info["roi"])].any()
        # the target slot and the object in it stay exactly as they were: the slot is visible in START
        keep = _canvas(target.slot_mask | target.object_mask, t)
        assert not changed[keep].any()
        x0, y0, x1, y1 = info["roi"]
        if where == "placement":
            centre = (int(round(info["center_y"])), int(round(info["center_x"])))
            assert alpha_roi[centre[0] - t.roi[1], centre[1] - t.roi[0]] > 0.5  # it lies on the placement object
        else:
            assert 0.25 <= info["visible"] <= 0.85 and (x0 == 0 or y0 == 0 or x1 == SIZE or y1 == SIZE)
    assert placed >= 6


def test_where_order_follows_the_weights_and_lists_every_fallback() -> None:
    weights = {"table": 0.5, "placement": 0.0, "other_slot": 0.2, "frame_edge": 0.3}
    firsts = collections.Counter()
    for i in range(2000):
        order = canvas.video_where_order(derive_seed(7, i), weights)
        assert sorted(order) == ["frame_edge", "other_slot", "table"] and order == canvas.video_where_order(derive_seed(7, i), weights)
        firsts[order[0]] += 1
    assert abs(firsts["table"] / 2000 - 0.5) < 0.05 and abs(firsts["frame_edge"] / 2000 - 0.3) < 0.05
    assert canvas.video_where_order(1, {"table": 0.0}) == []
