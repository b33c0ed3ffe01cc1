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


def test_the_noise_bank_is_the_rounded_noise_split_into_uint8_parts_and_the_same_every_time() -> None:
    normals = jitter.noise_normals(256)
    assert normals.dtype == np.float32 and normals.shape == (256, 256, 3) and not normals.flags.writeable
    assert abs(float(normals.mean())) < 0.01 and abs(float(normals.std()) - 1) < 0.005
    assert np.abs(normals).max() <= jitter.NOISE_CLIP_SIGMA and (np.abs(normals) > 3.9).mean() < 1e-3  # clipped at 4 sigma only
    positive, negative = jitter.noise_bank(256, 2.75)
    assert positive.dtype == negative.dtype == np.uint8 and not positive.flags.writeable
    np.testing.assert_array_equal(positive.astype(int) - negative, np.rint(2.75 * normals.astype(np.float64)))
    assert not ((positive > 0) & (negative > 0)).any()
    jitter.noise_normals.cache_clear()
    jitter.noise_bank.cache_clear()
    np.testing.assert_array_equal(jitter.noise_normals(256), normals)
    np.testing.assert_array_equal(jitter.noise_bank(256, 2.75)[1], negative)
    assert jitter.noise_bank_side(1024, 768) == 512 + jitter.NOISE_BANK_MARGIN  # a quadrant's window, anywhere in the margin


def test_the_noise_is_added_per_quadrant_from_each_window_and_saturated() -> None:
    """:func:`jitter.add_noise` on a frame of odd sides: every quadrant is its window of the bank
    added (with the drawn sign) and saturated at 0 and 255."""
    settings = _settings({"jitter_noise": 40.0}).camera
    frame = np.full((37, 51, 3), 128, np.uint8)
    frame[:, :5] = 250  # saturates above
    frame[:, -5:] = 3  # and below
    for seed in range(6):
        drawn = jitter.draw_jitter(seed, settings)
        if drawn.noise_sigma == 0:
            continue
        positive, negative = jitter.noise_bank(jitter.noise_bank_side(37, 51), drawn.noise_sigma)
        noise = drawn.noise_sign * (positive.astype(int) - negative)
        out = jitter.add_noise(frame.copy(), drawn)
        quadrants = jitter.quadrants(37, 51)
        assert sum((y1 - y0) * (x1 - x0) for y0, y1, x0, x1 in quadrants) == 37 * 51
        for (y0, y1, x0, x1), (oy, ox) in zip(quadrants, drawn.noise_windows, strict=True):
            window = noise[oy:oy + y1 - y0, ox:ox + x1 - x0]
            np.testing.assert_array_equal(out[y0:y1, x0:x1], np.clip(frame[y0:y1, x0:x1] + window, 0, 255))


def test_the_jitter_with_the_scene_light_is_light_glare_then_gains_and_offset_to_a_grey_level() -> None:
    """One frame through the camera with the scene light handed to it (as apply_style does without
    a defocus blur): the light, the glare (each saturated), then the channel gains and the offset; the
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
        expected = np.clip(np.rint(lit_first * gains + info["offset"]), 0, 255)  # one rounding, one saturation
        assert np.abs(out.astype(int) - expected).max() <= 1
        assert jpeg == encode_jpeg(out, info["jpeg_quality"])
