"""The scene's light (the same on START and END) and the camera (drawn per frame)."""
from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from datagen.canvas.settings import CameraSettings, LightSettings
from slotnet.seeding import derive_seed


def _smooth_field(rng: np.random.Generator, size: int, cells: int = 4) -> np.ndarray:
    """A smooth (size, size) float32 field in about [-1, 1]: a random linear ramp + low-frequency noise."""
    coarse = 32
    yy, xx = np.mgrid[0:coarse, 0:coarse].astype(np.float32) / (coarse - 1) - 0.5
    a = float(rng.uniform(0, 2 * np.pi))
    field = 2.0 * (np.cos(a) * xx + np.sin(a) * yy)
    noise = cv2.resize(rng.standard_normal((cells, cells)).astype(np.float32), (coarse, coarse), interpolation=cv2.INTER_CUBIC)
    field = 0.6 * field + 0.4 * np.clip(noise, -2, 2) / 2
    return cv2.resize(field.astype(np.float32), (size, size), interpolation=cv2.INTER_LINEAR)


def _cast_shadow(rng: np.random.Generator, size: int) -> tuple[np.ndarray, dict[str, Any]]:
    """A shadow from something out of view: a big blurred polygon (or bars, as of a window frame);
    the gain (S, S) float32 and its record."""
    work = min(size, 256)
    mask = np.zeros((work, work), np.uint8)
    bars = bool(rng.random() < 0.3)
    if bars:
        angle = float(rng.uniform(0, np.pi))
        for _ in range(int(rng.integers(1, 4))):
            offset = float(rng.uniform(-0.5, 0.5)) * work
            width = float(rng.uniform(0.03, 0.12)) * work
            c, s_ = np.cos(angle), np.sin(angle)
            mid = np.array([work / 2 + offset * -s_, work / 2 + offset * c])
            d = np.array([c, s_]) * work * 1.5
            n = np.array([-s_, c]) * width / 2
            pts = np.array([mid - d - n, mid + d - n, mid + d + n, mid - d + n], np.int32)
            cv2.fillPoly(mask, [pts], 255)
    else:
        cx, cy = rng.uniform(-0.2, 1.2, 2) * work
        angles = np.sort(rng.uniform(0, 2 * np.pi, 6))
        radii = rng.uniform(0.3, 0.9, 6) * work
        pts = np.stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)], 1)
        cv2.fillPoly(mask, [pts.astype(np.int32)], 255)
    blur = float(rng.uniform(0.003, 0.05)) * work
    soft = cv2.GaussianBlur(mask.astype(np.float32) / 255.0, (0, 0), max(0.5, blur))
    strength = float(rng.uniform(0.2, 0.55))
    shade = 1.0 - strength * cv2.resize(soft, (size, size), interpolation=cv2.INTER_LINEAR)
    return shade, {"bars": bars, "blur_px": round(blur * size / work, 3), "strength": round(strength, 4)}


def _glare(rng: np.random.Generator, size: int) -> tuple[np.ndarray, dict[str, Any]]:
    """Specular glare spots: additive (S, S) float32 in grey levels, and their record."""
    work = 64
    spots = np.zeros((work, work), np.float32)
    count = int(rng.integers(1, 4))
    for _ in range(count):
        cx, cy = rng.uniform(0, work, 2)
        rx, ry = rng.uniform(0.02, 0.15, 2) * work
        yy, xx = np.mgrid[0:work, 0:work].astype(np.float32)
        spots += np.exp(-(((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2)).astype(np.float32) * float(rng.uniform(0.3, 1.0))
    amplitude = float(rng.uniform(40.0, 140.0))
    glare = cv2.resize(np.clip(spots, 0, 1.5), (size, size), interpolation=cv2.INTER_CUBIC) * amplitude
    return glare, {"spots": count, "amplitude": round(amplitude, 3)}


def scene_light(size: int, seed: int, settings: LightSettings) -> tuple[np.ndarray | None, np.ndarray | None, float, dict[str, Any]]:
    """The scene's light, the same on both frames: gain (S, S, 3) float32 (gradient x cast shadow),
    additive glare (S, S, 3) float32 in grey levels, and a defocus sigma (px; 0: sharp). None where
    there is nothing."""
    rng = np.random.default_rng(derive_seed(seed, "scene_light"))
    info: dict[str, Any] = {}
    gain: np.ndarray | None = None
    if settings.light_gradient > 0:
        amount = float(rng.uniform(0.0, settings.light_gradient))
        gain = 1.0 + amount * _smooth_field(rng, size)
        info["gradient"] = round(amount, 4)
    if settings.shadow_prob > 0 and rng.random() < settings.shadow_prob:
        shade, info["cast_shadow"] = _cast_shadow(rng, size)
        gain = shade if gain is None else gain * shade
    glare: np.ndarray | None = None
    if settings.glare_prob > 0 and rng.random() < settings.glare_prob:
        glare, info["glare"] = _glare(rng, size)
    sigma = 0.0
    if settings.defocus_prob > 0 and settings.defocus_max > 0 and rng.random() < settings.defocus_prob:
        sigma = float(rng.uniform(0.25, 1.0)) * settings.defocus_max * size
        info["defocus_sigma_px"] = round(sigma, 4)
    gain3 = None if gain is None else cv2.merge([gain, gain, gain])
    glare3 = None if glare is None else cv2.merge([glare, glare, glare])
    return gain3, glare3, sigma, info


def light_frame(image: np.ndarray, gain: np.ndarray | None, glare: np.ndarray | None, sigma: float) -> np.ndarray:
    """``image * gain + glare`` (rounded), then the defocus blur (RGB uint8 (S, S, 3) -> new array)."""
    out = image
    if gain is not None:
        out = cv2.multiply(out, gain, dtype=cv2.CV_8U)  # uint8 x float32 -> rounded, saturated uint8
    if glare is not None:
        out = cv2.add(out, glare, dtype=cv2.CV_8U)
    if sigma > 0.3:
        out = cv2.GaussianBlur(out, (0, 0), sigma)
    return out if out is not image else image.copy()


def motion_blur(image: np.ndarray, seed: int, settings: CameraSettings) -> tuple[np.ndarray, dict[str, Any] | None]:
    """Camera motion blur of one frame (a line kernel) with probability ``motion_blur_prob``."""
    rng = np.random.default_rng(derive_seed(seed, "motion_blur"))
    if settings.motion_blur_prob <= 0 or settings.motion_blur_max <= 0 or rng.random() >= settings.motion_blur_prob:
        return image, None
    length = float(rng.uniform(0.2, 1.0)) * settings.motion_blur_max * image.shape[0]
    if length < 1.5:
        return image, None
    angle = float(rng.uniform(0, 180))
    k = int(np.ceil(length)) | 1
    kernel = np.zeros((k, k), np.float32)
    c = (k - 1) / 2.0
    dx, dy = np.cos(np.deg2rad(angle)) * length / 2, np.sin(np.deg2rad(angle)) * length / 2
    p0 = (int(round((c - dx) * 16)), int(round((c - dy) * 16)))
    p1 = (int(round((c + dx) * 16)), int(round((c + dy) * 16)))
    cv2.line(kernel, p0, p1, 1.0, 1, cv2.LINE_AA, 4)
    kernel /= max(float(kernel.sum()), 1e-6)
    return cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT), {"length_px": round(length, 3), "angle_deg": round(angle, 3)}


def photometric_jitter(image: np.ndarray, seed: int, settings: CameraSettings) -> tuple[np.ndarray, dict[str, Any]]:
    """``canvas.photometric_jitter``, one frame: exposure gain, white balance (per-channel gains), an
    offset, Gaussian sensor noise and a JPEG round trip (RGB uint8 (S, S, 3) -> same)."""
    rng = np.random.default_rng(derive_seed(seed, "photometric_jitter"))
    e, w = settings.jitter_exposure, settings.jitter_white_balance
    gain = float(rng.uniform(1.0 - e, 1.0 + e))
    balance = rng.uniform(1.0 - w, 1.0 + w, 3)
    offset = float(rng.uniform(-6.0, 6.0))
    noise_sigma = float(rng.uniform(0.0, settings.jitter_noise))
    q_lo, q_hi = settings.jitter_jpeg
    quality = int(rng.integers(q_lo, q_hi + 1))
    scale = tuple(float(v) for v in gain * balance) + (0.0,)
    out = cv2.multiply(image, scale, dtype=cv2.CV_8U)  # per-channel gain, rounded and saturated
    if noise_sigma > 0 or offset:
        # integer sensor noise (+ the offset) from cv2's generator, seeded from this frame's stream:
        # several times faster than numpy's normal at 1024² x 3
        noise = np.empty(image.shape, np.int16)
        cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
        cv2.randn(noise, (offset,) * 3, (noise_sigma,) * 3)
        out = cv2.add(out, noise, dtype=cv2.CV_8U)
    if quality < 100:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if ok:
            out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    return out, {"gain": round(gain, 6), "white_balance": [round(float(b), 6) for b in balance], "offset": round(offset, 6),
                 "noise_sigma": round(noise_sigma, 6), "jpeg_quality": quality}
