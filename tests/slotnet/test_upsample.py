"""`slotnet.imageio.upsample_linear`: OpenCV's bilinear resize for an upsampling, through its warp."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from slotnet.imageio import upsample_linear


@pytest.mark.parametrize("shape, side", [((64, 64), 256), ((64, 64, 3), 128), ((32, 48, 3), 192), ((128, 128, 3), 256)])
def test_uint8_matches_the_bilinear_resize_within_one_level(shape: tuple[int, ...], side: int) -> None:
    rng = np.random.default_rng(3)
    small = rng.integers(0, 256, shape, dtype=np.uint8)
    width = side * shape[1] // shape[0]
    resized = cv2.resize(small, (width, side), interpolation=cv2.INTER_LINEAR)
    warped = upsample_linear(small, width, side)
    assert warped.shape == resized.shape and warped.dtype == np.uint8
    difference = np.abs(warped.astype(np.int16) - resized)
    assert difference.max() <= 1
    assert difference.mean() < 0.2  # rounding, not a shifted grid (a half-pixel shift reads ~30 on noise)


def test_float32_is_the_resize_to_float_precision_and_keeps_the_edges() -> None:
    ramp = np.tile(np.arange(16, dtype=np.float32), (16, 1))  # 0..15 along x
    warped = upsample_linear(ramp, 64, 64)
    np.testing.assert_allclose(warped, cv2.resize(ramp, (64, 64), interpolation=cv2.INTER_LINEAR), atol=1e-4)
    # 4x: output pixel x samples source x / 4 - 0.375, clamped at the borders (the edge pixels repeat)
    assert warped[0, 0] == 0.0 and warped[0, 1] == 0.0 and warped[0, -1] == 15.0
    assert warped[5, 2] == pytest.approx(0.125) and warped[5, 3] == pytest.approx(0.375)
