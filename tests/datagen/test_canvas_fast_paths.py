"""The canvas's ROI-sized fast paths give the pixels of the whole-frame calls they replace."""
from __future__ import annotations

import cv2
import numpy as np

from datagen.canvas.geometry import dilated_full_mask, full_mask


def test_a_mask_dilated_over_its_roi_is_the_whole_frame_dilation() -> None:
    rng = np.random.default_rng(11)
    size = 96
    for case in range(60):
        x0, y0 = (int(v) for v in rng.integers(0, size - 2, 2))
        x1, y1 = int(rng.integers(x0 + 1, size + 1)), int(rng.integers(y0 + 1, size + 1))
        if case % 4 == 0:  # the patch at a frame edge: the dilation's border is the frame's
            x0, y0 = 0, 0
        patch = rng.random((y1 - y0, x1 - x0)) < 0.1
        grow = int(rng.integers(1, 30))
        whole = full_mask(patch, (x0, y0, x1, y1), size)
        expected = cv2.dilate(whole.view(np.uint8), np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)).view(bool)
        np.testing.assert_array_equal(dilated_full_mask(patch, (x0, y0, x1, y1), size, grow), expected)


def test_a_contact_shade_multiplied_through_cv2_is_numpys_broadcast() -> None:
    rng = np.random.default_rng(2)
    region = rng.integers(0, 256, (41, 67, 3), dtype=np.uint8)
    shade = (1.0 - 0.45 * rng.random((41, 67))).astype(np.float32)
    expected = cv2.convertScaleAbs(region.astype(np.float32) * shade[..., None])
    out = cv2.convertScaleAbs(cv2.multiply(region.astype(np.float32), cv2.merge([shade, shade, shade])))
    np.testing.assert_array_equal(out, expected)


def test_start_patch_copied_through_its_change_mask_as_boolean_indexing_did() -> None:
    rng = np.random.default_rng(4)
    frame = rng.integers(0, 256, (90, 120, 3), dtype=np.uint8)
    blended = rng.integers(0, 256, (31, 47, 3), dtype=np.uint8)
    change = rng.random((50, 70)) < 0.5
    inside = change[7:38, 11:58]  # a view into the ROI's mask, as composite_pair cuts it
    expected = frame.copy()
    expected[20:51, 30:77][inside] = blended[inside]
    region = frame[20:51, 30:77]
    region[...] = cv2.copyTo(blended, np.ascontiguousarray(inside).view(np.uint8), np.ascontiguousarray(region))
    np.testing.assert_array_equal(frame, expected)
