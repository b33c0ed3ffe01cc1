"""The scene light and the camera's jitter run strip by strip (datagen/canvas/strips.py): the same
bytes as the whole-frame passes one after another."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from datagen import canvas
from datagen.canvas import camera
from datagen.canvas.strips import run_in_strips
from slotnet.imageio import encode_jpeg
from tests.helpers.canvas import canvas_settings

LIT = {"light_gradient": 0.5, "shadow_prob": 1.0, "glare_prob": 1.0, "defocus_prob": 0.0}


def _frame(size: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.resize(rng.integers(0, 256, (12, 12, 3), dtype=np.uint8), (size, size), interpolation=cv2.INTER_CUBIC)


def _whole_frame_jitter(image: np.ndarray, seed: int, settings: canvas.CameraSettings) -> tuple[np.ndarray, bytes]:
    """The jitter as whole-frame passes: the per-channel affine, then the noise, then the JPEG."""
    jitter = camera.draw_jitter(seed, settings)
    out = cv2.transform(image, jitter.matrix)
    if jitter.noise_sigma > 0:
        h, w = image.shape[:2]
        oy, ox, sign = jitter.noise_window
        window = camera.noise_bank(max(h, w))[oy:oy + h, ox:ox + w]
        out = cv2.addWeighted(out, 1.0, window, sign * jitter.noise_sigma / camera.NOISE_BANK_SCALE, 0.0, dtype=cv2.CV_8U)
    return out, encode_jpeg(out, jitter.quality)


@pytest.mark.parametrize("rows", [1, 7, 32, 1000])
def test_passes_in_strips_of_any_height_give_the_whole_frame_result(rows: int) -> None:
    image = _frame(100, 0)
    field = _frame(100, 1)
    passes = [lambda s, y0, y1: cv2.multiply(s, field[y0:y1], scale=1 / 200), lambda s, y0, y1: cv2.add(s, s)]
    expected = cv2.add(*[cv2.multiply(image, field, scale=1 / 200)] * 2)
    np.testing.assert_array_equal(run_in_strips(image, passes, rows), expected)
    np.testing.assert_array_equal(run_in_strips(image, [], rows), image)


@pytest.mark.parametrize("size", [96, 130])
def test_light_and_jitter_in_strips_are_the_whole_frame_light_then_jitter(size: int) -> None:
    settings = canvas_settings(LIT)
    for seed in range(6):
        image = _frame(size, seed)
        gain, glare, sigma, _ = canvas.scene_light(size, seed, settings.light)
        assert gain is not None and glare is not None and sigma == 0.0
        lit = canvas.light_frame(image, gain, glare, 0.0)
        np.testing.assert_array_equal(run_in_strips(image, camera.light_passes(gain, glare), 32), lit)
        out, info, jpeg = canvas.photometric_jitter(image, seed, settings.camera, camera.light_passes(gain, glare))
        expected, expected_jpeg = _whole_frame_jitter(lit, seed, settings.camera)
        np.testing.assert_array_equal(out, expected)
        assert jpeg == expected_jpeg and info == camera.draw_jitter(seed, settings.camera).record


def test_the_styled_pair_lights_start_whole_as_light_pair_does() -> None:
    """With no defocus START is lit whole in the camera's strips; light_pair lights it only where it
    differs from END: the same pixels."""
    settings = canvas_settings(dict(LIT, photometric_jitter=False, motion_blur_prob=0.0))
    end = _frame(128, 3)
    start = end.copy()
    start[40:70, 50:90] = 20
    for seed in range(4):
        gain, glare, sigma, _ = canvas.scene_light(128, seed, settings.light)
        lit_start, lit_end = canvas.light_pair(start, end, gain, glare, sigma)
        passes = camera.light_passes(gain, glare)
        np.testing.assert_array_equal(run_in_strips(start, passes), lit_start)
        np.testing.assert_array_equal(run_in_strips(end, passes), lit_end)
