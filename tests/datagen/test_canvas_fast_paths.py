"""The canvas's ROI-sized fast paths give the pixels of the whole-frame calls they replace."""
from __future__ import annotations

import cv2
import numpy as np

from datagen.canvas.camera import filter_line, line_kernel
from datagen.canvas.geometry import (
    affine_matrix,
    bbox_roi,
    blend,
    dilated_full_mask,
    full_mask,
    roi_matrix,
    transform_points,
    warp_alpha,
    warp_image,
)
from slotnet.imageio import differing_pixels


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


def _replicated_warp(image: np.ndarray, matrix: np.ndarray, roi: tuple[int, int, int, int]) -> np.ndarray:
    """The warp :func:`warp_image` replaces: the whole crop warped with OpenCV's replicated border."""
    return cv2.warpAffine(image, roi_matrix(matrix, roi), (roi[2] - roi[0], roi[3] - roi[1]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)


def test_an_image_warp_gives_the_replicated_border_pixels_wherever_the_alpha_reaches() -> None:
    rng = np.random.default_rng(5)
    exact = reached = 0
    for _ in range(80):
        h, w = (int(v) for v in rng.integers(8, 160, 2))
        image = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        alpha = np.ones((h, w), np.float32)  # the worst case: a foreground up to the crop's edge
        matrix = affine_matrix((h, w), float(rng.uniform(0.3, 2.5)), float(rng.uniform(-180, 180)),
                               (float(rng.uniform(0, 256)), float(rng.uniform(0, 256))))
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
        roi = bbox_roi(transform_points(matrix, corners), 256, pad=1)
        if roi[2] <= roi[0] or roi[3] <= roi[1]:
            continue
        where = warp_alpha(alpha, matrix, roi) > 0
        diff = np.abs(warp_image(image, matrix, roi).astype(int) - _replicated_warp(image, matrix, roi)).max(axis=2)[where]
        assert diff.max() <= 1  # a rounding of the moved inverse, at most; no dark fringe from the zero beyond
        exact, reached = exact + int((diff == 0).sum()), reached + int(where.sum())
    assert reached > 100_000 and exact / reached > 0.999


def test_differing_pixels_is_numpys_any_over_the_channels() -> None:
    rng = np.random.default_rng(8)
    a = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    b = a.copy()
    for channel in range(3):  # one channel at a time, by 1 and by 255
        b[rng.random((37, 53)) < 0.1, channel] += np.uint8(1 if channel else 255)
    np.testing.assert_array_equal(differing_pixels(a, b), np.any(a != b, axis=2))
    assert not differing_pixels(a, a.copy()).any()


def test_blend_is_blendlinear_within_rounding_and_exact_where_alpha_is_0_or_1() -> None:
    rng = np.random.default_rng(9)
    fg = rng.integers(0, 256, (63, 71, 3), dtype=np.uint8)
    bg = rng.integers(0, 256, (63, 71, 3), dtype=np.uint8)
    alpha = rng.random((63, 71)).astype(np.float32)
    alpha[:20] = 1.0
    alpha[40:] = 0.0
    out = blend(fg, bg, alpha)
    reference = cv2.blendLinear(fg, bg, alpha, 1.0 - alpha)
    assert out.dtype == np.uint8 and np.abs(out.astype(int) - reference).max() <= 1
    np.testing.assert_array_equal(out[:20], fg[:20])
    np.testing.assert_array_equal(out[40:], bg[40:])
    region = np.zeros((80, 90, 3), np.uint8)
    region[5:68, 9:80] = bg
    np.testing.assert_array_equal(blend(fg, region[5:68, 9:80], alpha), out)  # a view of a frame, as the canvas passes it
    fg_f, bg_f = fg.astype(np.float32) / 255, bg.astype(np.float32) / 255  # float32 (the procedural background's)
    out_f = blend(fg_f, bg_f, alpha)
    assert out_f.dtype == np.float32 and np.abs(out_f - cv2.blendLinear(fg_f, bg_f, alpha, 1.0 - alpha)).max() < 1e-4


def test_a_line_filtered_through_its_nonzero_box_is_the_square_kernels_filter() -> None:
    rng = np.random.default_rng(12)
    image = cv2.resize(rng.integers(0, 256, (16, 16, 3), dtype=np.uint8), (96, 80), interpolation=cv2.INTER_CUBIC)
    for length in (1.6, 4.2, 7.5, 10.9, 11.3, 12.0):  # 11.3 and 12: a 13 x 13 square, which filter2D sums by DFT
        for angle in (0.0, 17.0, 45.0, 90.0, 133.0):
            kernel = line_kernel(length, angle)
            expected = cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT)
            diff = np.abs(filter_line(image, kernel).astype(int) - expected)
            assert diff.max() <= (0 if kernel.shape[0] <= 11 else 1), (length, angle)

