"""The scene light's and the sensor's full-frame fields in their compact forms: an 8-bit gain field,
a uint8 glare, an int16 noise bank; each gives what the float computation would, to the grey level."""
from __future__ import annotations

import cv2
import numpy as np

from datagen import canvas
from datagen.canvas import jitter
from slotnet.imageio import encode_jpeg
from tests.helpers.canvas import canvas_settings as _settings


def _image(size: int = 128, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, (size, size, 3), dtype=np.uint8)


def test_a_flat_gain_is_the_rounded_float_product() -> None:
    image = _image()
    for value in (0.37, 0.8, 1.0, 1.31):
        lit = canvas.LightGain.upsampled(np.full((8, 8), value, np.float32), 128).apply(image)
        expected = np.clip(np.rint(image * np.float64(value)), 0, 255)
        assert np.abs(lit.astype(int) - expected).max() <= 1 and (lit == expected).mean() > 0.99


def test_a_smooth_gain_field_at_8_bits_is_within_a_grey_level_or_two_of_the_float_one() -> None:
    image = _image()
    yy, xx = np.mgrid[0:16, 0:16].astype(np.float32) / 15
    small = (0.55 + 0.8 * xx * (1 - 0.5 * yy)).astype(np.float32)  # 0.55 .. 1.35, like gradient x shadow
    lit = canvas.LightGain.upsampled(small, 128).apply(image).astype(int)
    field = cv2.resize(cv2.merge([small] * 3), (128, 128), interpolation=cv2.INTER_LINEAR)
    exact = cv2.multiply(image, field, dtype=cv2.CV_8U).astype(int)
    assert np.abs(lit - exact).max() <= 2 and np.abs(lit - exact).mean() < 0.5
    negative = canvas.LightGain.upsampled(np.full((4, 4), -0.2, np.float32), 128).apply(image)
    assert not negative.any()  # a gain below 0 darkens to black, as the saturating float product does


def test_scene_light_gives_an_8_bit_gain_and_a_uint8_glare_that_brightens_only() -> None:
    settings = _settings({"light_gradient": 0.5, "shadow_prob": 1.0, "glare_prob": 1.0}).light
    image = np.full((96, 96, 3), 100, np.uint8)
    for seed in range(6):
        gain, glare, _, info = canvas.scene_light(96, seed, settings)
        assert isinstance(gain, canvas.LightGain) and gain.field.dtype == np.uint8 and gain.field.max() == 255
        assert glare is not None and glare.dtype == np.uint8 and glare.shape == (96, 96, 3)
        assert glare.max() > 0.3 * 40 and (glare[..., 0] == glare[..., 2]).all()  # grey spots, visible
        assert {"gradient", "cast_shadow", "glare"} <= set(info)
        lit = canvas.light_frame(image, None, glare, 0.0)
        assert (lit.astype(int) - 100 == np.minimum(glare.astype(int), 155)).all()  # added, saturated


def test_the_noise_bank_is_uint8_standard_normals_at_its_scale_and_the_same_every_time() -> None:
    bank = jitter.noise_bank(256)
    assert bank.dtype == np.uint8 and bank.shape == (256 + jitter.NOISE_BANK_MARGIN,) * 2 + (3,)
    assert not bank.flags.writeable
    normals = (bank.astype(np.float64) - jitter.NOISE_BANK_BIAS) / jitter.NOISE_BANK_SCALE
    assert abs(normals.mean()) < 0.01 and abs(normals.std() - 1) < 0.005
    assert normals.min() >= -4.0 and normals.max() <= 4.0 and (np.abs(normals) > 3.9).mean() < 1e-3  # clipped at 4 sigma only
    jitter.noise_bank.cache_clear()
    np.testing.assert_array_equal(jitter.noise_bank(256), bank)


def test_the_jitter_with_the_scene_light_is_light_glare_gains_then_offset_to_a_grey_level() -> None:
    """One frame through the camera with the scene light handed to it (as apply_style does without
    a defocus blur): the light, the glare, the channel gains (each saturated), then the offset; the
    same bytes as lighting the frame first, and within a grey level of the float chain."""
    lit = _settings({"light_gradient": 0.5, "shadow_prob": 1.0, "glare_prob": 1.0, "jitter_noise": 0.0})
    image = _image(96, 5)
    for seed in range(6):
        gain, glare, _, _ = canvas.scene_light(96, seed, lit.light)
        assert gain is not None and glare is not None
        out, info, jpeg = canvas.photometric_jitter(image, seed, lit.camera, gain, glare)
        lit_first = canvas.light_frame(image, gain, glare, 0.0)
        np.testing.assert_array_equal(out, canvas.photometric_jitter(lit_first, seed, lit.camera)[0])
        gains = info["gain"] * np.asarray(info["white_balance"])
        gained = np.clip(np.rint(lit_first * gains), 0, 255)
        expected = np.clip(np.rint(gained + info["offset"]), 0, 255)
        assert np.abs(out.astype(int) - expected).max() <= 1
        assert jpeg == encode_jpeg(out, info["jpeg_quality"])
