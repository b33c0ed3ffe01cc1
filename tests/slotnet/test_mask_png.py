"""Mask PNGs written by slotnet.imageio (numpy bit packing + zlib): they decode to the mask, and
they are the bytes libpng writes through cv2 with the same settings (1 bit, no filter, RLE)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from slotnet.imageio import decode_mask, encode_mask_png

CV2_BILEVEL = [cv2.IMWRITE_PNG_BILEVEL, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]


def _mask(h: int, w: int, seed: int, blur: float) -> np.ndarray:
    noise = np.random.default_rng(seed).random((h, w)).astype(np.float32)
    return cv2.GaussianBlur(noise, (0, 0), blur) > 0.5


@pytest.mark.parametrize(("h", "w", "blur"), [(1024, 1024, 3.0), (1024, 1024, 0.7), (300, 1000, 2.0), (64, 64, 1.0),
                                              (37, 13, 1.0), (1, 9, 0.5)])
def test_a_mask_png_decodes_to_the_mask_and_matches_libpng_byte_for_byte(h: int, w: int, blur: float) -> None:
    mask = _mask(h, w, h * w, blur)
    data = encode_mask_png(mask)
    np.testing.assert_array_equal(decode_mask(data, "mask.png", (h, w)), mask)
    raw = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint8 and set(np.unique(raw)) <= {0, 255}
    assert encode_mask_png(mask.view(np.uint8) * 7) == data  # any non-zero value is in the mask
    if hasattr(cv2, "IMWRITE_PNG_FILTER"):  # OpenCV >= 4.10 can switch libpng's row filter off
        ok, buf = cv2.imencode(".png", mask.view(np.uint8), CV2_BILEVEL + [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE])
        assert ok and buf.tobytes() == data


def test_empty_and_full_masks_round_trip() -> None:
    for mask in (np.zeros((50, 70), bool), np.ones((50, 70), bool)):
        np.testing.assert_array_equal(decode_mask(encode_mask_png(mask), "mask.png"), mask)
