"""The scene's light (the same on START and END) and the camera's blur (drawn per frame; its
photometric jitter: :mod:`datagen.canvas.jitter`)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from datagen.canvas.settings import CameraSettings, LightSettings
from slotnet.imageio import upsample_linear
from slotnet.seeding import derive_seed


def _smooth_field(rng: np.random.Generator, size: int, cells: int = 4) -> np.ndarray:
    """A smooth (size, size) float32 field in about [-1, 1]: a random linear ramp + low-frequency noise."""
    coarse = 32
    yy, xx = np.mgrid[0:coarse, 0:coarse].astype(np.float32) / (coarse - 1) - 0.5
    a = float(rng.uniform(0, 2 * np.pi))
    field = 2.0 * (np.cos(a) * xx + np.sin(a) * yy)
    noise = cv2.resize(rng.standard_normal((cells, cells)).astype(np.float32), (coarse, coarse), interpolation=cv2.INTER_CUBIC)
    field = 0.6 * field + 0.4 * np.clip(noise, -2, 2) / 2
    return upsample_linear(field.astype(np.float32), size, size)


def _cast_shadow(rng: np.random.Generator, size: int) -> tuple[np.ndarray, dict[str, Any]]:
    """A shadow from something out of view: a big blurred polygon (or bars, as of a window frame);
    the gain (W, W) float32 at the light's work side W = min(S, 256), and its record."""
    work = light_work_side(size)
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
    return 1.0 - strength * soft, {"bars": bars, "blur_px": round(blur * size / work, 3), "strength": round(strength, 4)}


def _glare(rng: np.random.Generator, size: int) -> tuple[np.ndarray, dict[str, Any]]:
    """Specular glare spots: additive (S, S, 3) uint8 grey levels, and their record. Rounding the
    glare before a saturating add to a uint8 frame gives what rounding the sum would."""
    work = 64
    spots = np.zeros((work, work), np.float32)
    count = int(rng.integers(1, 4))
    for _ in range(count):
        cx, cy = rng.uniform(0, work, 2)
        rx, ry = rng.uniform(0.02, 0.15, 2) * work
        yy, xx = np.mgrid[0:work, 0:work].astype(np.float32)
        spots += np.exp(-(((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2)).astype(np.float32) * float(rng.uniform(0.3, 1.0))
    amplitude = float(rng.uniform(40.0, 140.0))
    # grey: one channel, cubic to the light's work side, then bilinear (cheap on uint8) to S
    mid = light_work_side(size)
    grey = cv2.resize(np.clip(spots, 0, 1.5) * amplitude, (mid, mid), interpolation=cv2.INTER_CUBIC)
    grey = upsample_linear(cv2.convertScaleAbs(grey), size, size)
    return cv2.merge([grey, grey, grey]), {"spots": count, "amplitude": round(amplitude, 3)}


def light_work_side(size: int) -> int:
    """The side the smooth light fields (gradient, cast shadow) are drawn at before one upsampling."""
    return min(size, 256)


@dataclass(frozen=True)
class LightGain:
    """The light's gain over a frame, ``field * scale``: ``field`` (h, w, 3) uint8, its peak at 255.
    The field is smooth, so 8 bits (a step of 1/255 of the peak) do: a quarter of the memory
    traffic of float32 in the full-frame resize and multiply."""

    field: np.ndarray
    scale: float

    @classmethod
    def upsampled(cls, gain: np.ndarray, size: int) -> "LightGain":
        """From a small (w, w) float32 gain (negative = 0), bilinear to (size, size) (one grey channel
        resized, then merged: half the time of resizing three)."""
        gain = np.maximum(gain, 0.0)
        peak = max(float(gain.max()), 1e-6)
        grey = upsample_linear(cv2.convertScaleAbs(gain, alpha=255.0 / peak), size, size)
        return cls(cv2.merge([grey, grey, grey]), peak / 255.0)

    def window(self, x0: int, y0: int, x1: int, y1: int) -> "LightGain":
        return LightGain(self.field[y0:y1, x0:x1], self.scale)

    def apply(self, image: np.ndarray) -> np.ndarray:
        """``image * gain``, rounded and saturated (uint8 (h, w, 3) -> new array)."""
        return cv2.multiply(image, self.field, scale=self.scale)


def scene_light(size: int, seed: int, settings: LightSettings) -> tuple[LightGain | None, np.ndarray | None, float, dict[str, Any]]:
    """The scene's light, the same on both frames: the gain (gradient x cast shadow), additive glare
    (S, S, 3) uint8 in grey levels, and a defocus sigma (px; 0: sharp). None where there is
    nothing. The fields are smooth: drawn small, upsampled once."""
    rng = np.random.default_rng(derive_seed(seed, "scene_light"))
    info: dict[str, Any] = {}
    work = light_work_side(size)
    gain: np.ndarray | None = None
    if settings.light_gradient > 0:
        amount = float(rng.uniform(0.0, settings.light_gradient))
        gain = 1.0 + amount * _smooth_field(rng, work)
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
    return None if gain is None else LightGain.upsampled(gain, size), glare, sigma, info


DEFOCUS_MIN_SIGMA_PX = 0.3  # a defocus sigma up to this is not drawn (the frame stays sharp)


# (divisor, smallest sigma px): a blur this wide runs on a grid this much smaller. From sigma 2 the
# half-resolution blur is the full one within 0.25 grey levels on average, with the same Laplacian
# std (tests/datagen/test_canvas.py); a sigma 2 blur at full resolution costs 4-5 ms a 1024² frame
DEFOCUS_GRIDS = ((4, 6.0), (2, 2.0))


def defocus_factor(sigma: float, shape: tuple[int, ...]) -> int:
    """The resolution divisor of a defocus blur of ``sigma`` px on a frame of ``shape``: a large blur
    runs on a 2x or 4x smaller frame (when both sides allow, :data:`DEFOCUS_GRIDS`), a small one at
    full resolution."""
    for factor, smallest in DEFOCUS_GRIDS:
        if sigma >= smallest and shape[0] % factor == 0 and shape[1] % factor == 0:
            return factor
    return 1


def defocus(image: np.ndarray, sigma: float, factor: int) -> np.ndarray:
    """Gaussian blur of ``sigma`` px, at 1 / ``factor`` of the resolution (the image's sides are
    multiples of ``factor``): area-downsampled, blurred, bilinear-upsampled, with the blur of the two
    resamplings (about factor² / 4 px²) taken off the small blur's variance."""
    if factor == 1:
        return cv2.GaussianBlur(image, (0, 0), sigma)
    h, w = image.shape[:2]
    small = cv2.resize(image, (w // factor, h // factor), interpolation=cv2.INTER_AREA)
    low = math.sqrt(max(sigma * sigma - factor * factor / 4.0, 0.25 * factor * factor)) / factor
    return upsample_linear(cv2.GaussianBlur(small, (0, 0), low), w, h)


def light_frame(image: np.ndarray, gain: LightGain | None, glare: np.ndarray | None, sigma: float,
                factor: int = 1) -> np.ndarray:
    """``image * gain + glare`` (rounded), then the defocus blur at 1 / ``factor`` resolution (RGB uint8
    (h, w, 3) -> new array). ``glare``: (h, w, 3) uint8 or None."""
    out = image
    if gain is not None:
        out = gain.apply(out)
    if glare is not None:
        out = cv2.add(out, glare)  # saturating
    if sigma > DEFOCUS_MIN_SIGMA_PX:
        out = defocus(out, sigma, factor)
    return out if out is not image else image.copy()


def differing_box(a: np.ndarray, b: np.ndarray) -> tuple[int, int, int, int] | None:
    """(x0, y0, x1, y1) exclusive bbox of the pixels where two (h, w, 3) uint8 frames differ, or None."""
    diff = cv2.absdiff(a, b).reshape(a.shape[0], -1)  # (h, w * 3): a channel's column is x * 3 + c
    bx, by, bw, bh = cv2.boundingRect(diff)
    if bw == 0 or bh == 0:
        return None
    return bx // 3, by, (bx + bw + 2) // 3, by + bh


def _grow(box: tuple[int, int, int, int], pad: int, h: int, w: int, align: int) -> tuple[int, int, int, int]:
    """``box`` grown by ``pad``, its corners moved out to multiples of ``align``, clipped to the frame."""
    x0, y0 = (max(0, v - pad) // align * align for v in box[:2])
    x1, y1 = (-(-(v + pad) // align) * align for v in box[2:])
    return x0, y0, min(w, x1), min(h, y1)


def light_pair(start: np.ndarray, end: np.ndarray, gain: LightGain | None, glare: np.ndarray | None,
               sigma: float, box: tuple[int, int, int, int] | None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`light_frame` of both frames, lighting END whole and START only where it differs from
    END (the frames are equal elsewhere): pixel for pixel the same as lighting both whole. ``box``:
    (x0, y0, x1, y1) outside which the frames are known to be equal (None: equal everywhere), e.g.
    :func:`differing_box` or :meth:`datagen.canvas.composite.PlacedPair.differing_box`."""
    h, w = end.shape[:2]
    factor = defocus_factor(sigma, end.shape)
    lit_end = light_frame(end, gain, glare, sigma, factor)
    lit_start = lit_end.copy()
    if box is None:
        return lit_start, lit_end
    # the blur kernel's radius (3 sigma), the resamplings' support and a margin; regions on the small grid
    reach = int(np.ceil(4.0 * sigma)) + 2 * factor + 2 if sigma > DEFOCUS_MIN_SIGMA_PX else 0
    x0, y0, x1, y1 = _grow(box, reach, h, w, factor)  # what the difference reaches after the blur
    sx0, sy0, sx1, sy1 = _grow(box, 2 * reach, h, w, factor)  # what those pixels are computed from
    region = light_frame(start[sy0:sy1, sx0:sx1], None if gain is None else gain.window(sx0, sy0, sx1, sy1),
                         None if glare is None else glare[sy0:sy1, sx0:sx1], sigma, factor)
    lit_start[y0:y1, x0:x1] = region[y0 - sy0:y1 - sy0, x0 - sx0:x1 - sx0]
    return lit_start, lit_end


def line_kernel(length: float, angle_deg: float) -> np.ndarray:
    """A normalised anti-aliased line kernel (k, k) float32 of ``length`` px at ``angle_deg``."""
    k = int(np.ceil(length)) | 1
    kernel = np.zeros((k, k), np.float32)
    c = (k - 1) / 2.0
    dx, dy = np.cos(np.deg2rad(angle_deg)) * length / 2, np.sin(np.deg2rad(angle_deg)) * length / 2
    p0 = (int(round((c - dx) * 16)), int(round((c - dy) * 16)))
    p1 = (int(round((c + dx) * 16)), int(round((c + dy) * 16)))
    cv2.line(kernel, p0, p1, 1.0, 1, cv2.LINE_AA, 4)
    kernel /= max(float(kernel.sum()), 1e-6)
    return kernel


MOTION_BLUR_FULL_MAX_PX = 12.0  # longer streaks are drawn at half resolution (a streak costs about its length in taps per pixel)


def draw_motion_blur(seed: int, settings: CameraSettings, height: int) -> tuple[float, float] | None:
    """The camera motion blur of the frame with ``seed`` and ``height`` rows: (length px, angle deg)
    with probability ``motion_blur_prob`` (None: no blur, or a streak too short to matter)."""
    rng = np.random.default_rng(derive_seed(seed, "motion_blur"))
    if settings.motion_blur_prob <= 0 or settings.motion_blur_max <= 0 or rng.random() >= settings.motion_blur_prob:
        return None
    length = float(rng.uniform(0.2, 1.0)) * settings.motion_blur_max * height
    if length < 1.5:
        return None
    return length, float(rng.uniform(0, 180))


def filter_line(image: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """``cv2.filter2D`` of ``image`` with a square line ``kernel`` (reflected border), through the
    kernel's non-zero box with the square's centre as its anchor: the same sums, and never OpenCV's
    DFT path, which a 13 x 13 kernel takes (10x slower than the direct sum of a line's taps)."""
    ys, xs = np.nonzero(kernel)
    if not len(ys):
        return image.copy()
    y0, x0 = int(ys.min()), int(xs.min())
    box = np.ascontiguousarray(kernel[y0:int(ys.max()) + 1, x0:int(xs.max()) + 1])
    centre = (kernel.shape[1] // 2 - x0, kernel.shape[0] // 2 - y0)
    return cv2.filter2D(image, -1, box, anchor=centre, borderType=cv2.BORDER_REFLECT)


def apply_motion_blur(image: np.ndarray, length: float, angle: float) -> tuple[np.ndarray, dict[str, Any]]:
    """A streak of ``length`` px at ``angle`` over ``image`` (a line kernel; a long streak is drawn at
    half resolution), and its record."""
    record = {"length_px": round(length, 3), "angle_deg": round(angle, 3)}
    h, w = image.shape[:2]
    if length <= MOTION_BLUR_FULL_MAX_PX or h % 2 or w % 2:
        return filter_line(image, line_kernel(length, angle)), record
    small = cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    small = filter_line(small, line_kernel(length / 2, angle))
    return upsample_linear(small, w, h), dict(record, resolution=0.5)


def motion_blur(image: np.ndarray, seed: int, settings: CameraSettings) -> tuple[np.ndarray, dict[str, Any] | None]:
    """Camera motion blur of one frame (a line kernel) with probability ``motion_blur_prob``; a long
    streak is drawn at half resolution."""
    streak = draw_motion_blur(seed, settings, image.shape[0])
    return (image, None) if streak is None else apply_motion_blur(image, *streak)
