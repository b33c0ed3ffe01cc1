"""The procedural background's fast paths give the floats of the calls they replace, bit for bit."""
from __future__ import annotations

import colorsys

import cv2
import numpy as np
import pytest

from datagen.outpaint.distractors import _Window
from datagen.outpaint.shading import shade_fill, soft_shadow, tinted
from datagen.render.draw import hsv


@pytest.mark.parametrize("shape", [(37, 53), (512, 512)])
def test_tinted_is_the_one_to_three_channel_transform(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(3)
    grey = (1.0 + 0.3 * rng.standard_normal(shape)).astype(np.float32)
    rgb = rng.random(3).astype(np.float32)
    expected = cv2.transform(grey, rgb.reshape(3, 1))
    out = tinted(grey, rgb)
    assert out.dtype == np.float32 and out.shape == (*shape, 3)
    np.testing.assert_array_equal(out, expected)
    flipped = grey[::-1, ::-1]  # a view, as a flipped cached pattern may be
    np.testing.assert_array_equal(tinted(flipped, rgb), cv2.transform(np.ascontiguousarray(flipped), rgb.reshape(3, 1)))


def test_hsv_clips_saturation_and_value_as_np_clip_did() -> None:
    for h, s, v in [(0.3, 1.4, -0.2), (1.7, -0.5, 0.5), (0.05, 0.5, 2.0), (0.9, 0.0, 1.0)]:
        expected = colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1)))
        assert hsv(h, s, v) == expected


def test_a_distractor_filled_through_its_shadow_mask_is_the_one_drawn_twice() -> None:
    rng = np.random.default_rng(5)
    region = rng.random((120, 140, 3)).astype(np.float32)
    old, new = region.copy(), region.copy()
    a = 0.7
    win_old, win_new = _Window(old, 60.0, 55.0, 30.0, a), _Window(new, 60.0, 55.0, 30.0, a)
    colour = np.float32([0.8, 0.3, 0.2])
    # the old path: the shape drawn for the shadow, then drawn again for the fill
    shape = win_old.circle(22.0)
    moved = cv2.warpAffine(win_old.mask_of(shape), np.float32([[1, 0, win_old.sdx], [0, 1, win_old.sdy]]), (140, 120))
    soft_shadow(old, moved, max(1.0, 30.0 * 0.12))
    shade_fill(old, win_old.mask_of(shape), colour, "bevel", a)
    win_new.fill(win_new.shadow(win_new.circle(22.0)), colour, "bevel")
    np.testing.assert_array_equal(new, old)
    assert not np.array_equal(new, region)  # something was drawn


def test_occupied_cells_over_the_alpha_box_are_those_of_the_whole_frame() -> None:
    from datagen.outpaint.procedural import occupied_cells

    rng = np.random.default_rng(8)
    for size in (1024, 512, 640, 96):  # 96: not a multiple of the grid (the whole frame is resized)
        for _ in range(15):
            alpha = np.zeros((size, size), np.float32)
            x0, y0 = (int(v) for v in rng.integers(0, size - 4, 2))
            x1, y1 = int(rng.integers(x0 + 1, size + 1)), int(rng.integers(y0 + 1, size + 1))
            patch = rng.random((y1 - y0, x1 - x0)).astype(np.float32)
            patch[patch < 0.4] = 0.0
            alpha[y0:y1, x0:x1] = patch * 0.02  # faint: near the cells' 0.005 threshold
            whole = cv2.resize(alpha, (64, 64), interpolation=cv2.INTER_AREA) > 0.005
            np.testing.assert_array_equal(occupied_cells(alpha, (x0, y0, x1, y1)), whole)
            np.testing.assert_array_equal(occupied_cells(alpha), whole)
    assert not occupied_cells(None).any()
