"""Every task of the registry renders: exact slot / object masks and oracle start images."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from datagen.render import render_task
from datagen.render.scene import tilt_homography
from datagen.sources.procedural import ProceduralSource
from datagen.tasks import all_tasks, get_task

SIZE = 96
CFG = {"num_sources": 3, "source": {"size": SIZE}}


def _dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


@pytest.mark.parametrize("task", [t.name for t in all_tasks()])
def test_task_renders_with_exact_masks_and_oracle_starts(task: str) -> None:
    source = ProceduralSource(CFG)
    source_id = source.source_ids(task)[1]
    image = source.load(task, source_id, seed=11)
    h, w = image.size
    assert max(h, w) == SIZE and image.end_image.dtype == np.uint8 and image.end_image.shape == (h, w, 3)
    alpha = image.foreground_alpha
    assert alpha.dtype == np.float32 and alpha.shape == (h, w)
    assert alpha.min() == 0.0 and alpha.max() == pytest.approx(1.0, abs=1e-4)  # transparent table around
    json.dumps(image.params)  # every recorded parameter is JSON-serialisable
    assert image.params["task"] == task and image.params["family"] == get_task(task).family
    n_slots = len(image.params["slots"])
    assert image.slots, "at least one filled slot"
    if n_slots >= 2:
        assert image.params["empty_slots"], "partly filled: at least one empty slot"
    radius = max(2, round(0.01 * SIZE)) + 3  # shadow clip radius + antialiased edge + warp interpolation
    for slot in image.slots:
        assert slot.slot_mask.dtype == bool and slot.slot_mask.shape == (h, w) and slot.slot_mask.any()
        assert slot.object_mask.any()
        assert not np.array_equal(slot.slot_mask, slot.object_mask)
        start = slot.start_image
        assert start is not None and start.shape == image.end_image.shape and start.dtype == np.uint8
        changed = np.any(start != image.end_image, axis=2) | (slot.start_alpha != alpha)
        assert changed[slot.object_mask].mean() > 0.5, "the pick object is gone from START"
        allowed = _dilate(slot.slot_mask | slot.object_mask, radius)
        assert not changed[~allowed].any(), "START differs from END outside the slot + object"
        # and the change stays near the object itself (its shadow is short)
        assert not changed[~_dilate(slot.object_mask, 4 * radius)].any()


def test_slot_mask_is_the_cavity_not_the_object() -> None:
    # egg carton: the cavity (slot) is larger than the egg inside it, and contains most of it
    result = render_task(get_task("egg in egg carton"), 160, seed=5)
    for slot_id, obj in result.object_masks.items():
        slot = result.slot_masks[slot_id]
        assert slot.sum() > obj.sum()
        assert (slot & obj).sum() / obj.sum() > 0.8
    empty = [s for s in result.slot_masks if s not in result.start_images]
    assert empty and all(result.slot_masks[s].any() for s in empty)
    # the END image inside a filled cavity differs from its START (the egg is there)
    for slot_id, start in result.start_images.items():
        assert np.any(start[result.object_masks[slot_id]] != result.end_image[result.object_masks[slot_id]])


def test_standing_pick_object_changes_the_start_alpha() -> None:
    # bread sticks out above the toaster: in START that area is background (alpha 0)
    source = ProceduralSource({"num_sources": 1, "source": {"size": 128}})
    image = source.load("bread in toaster", "bread_in_toaster_0000", seed=2)
    slot = image.slots[0]
    above = slot.object_mask & (image.foreground_alpha > 0.99) & (slot.start_alpha < 0.01)
    assert above.sum() > 20


def test_tilt_homography_keeps_the_bottom_corners() -> None:
    homography = tilt_homography(100, 200, keystone=0.1, squash=0.05, skew=0.0)
    corners = cv2.perspectiveTransform(np.float32([[[0, 0], [200, 0], [200, 100], [0, 100]]]), homography)[0]
    np.testing.assert_allclose(corners, [[10, 5], [190, 5], [200, 100], [0, 100]], atol=1e-3)


def test_canvas_layout_and_partial_filling() -> None:
    from datagen.render.common import canvas_for, choose_filled

    # extent 2 x 1 at long side 100: margin 7 px, scale (100 - 14) / 2 = 43 px per unit
    assert canvas_for(2.0, 1.0, 100) == (57, 100, 43.0, 7.0, 7.0)
    rng = np.random.default_rng(0)
    for count in (1, 2, 3, 12):
        for _ in range(20):
            filled = choose_filled(rng, count)
            assert len(filled) == count and any(filled)
            assert count == 1 or not all(filled)
