"""Training augmentation: one set of geometric and colour parameters for start, end and mask, plus the
camera differences drawn per frame. Randomness comes from the caller's generator (one per sample)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import cv2
import numpy as np

from slotnet.sections import build_section, setting


@dataclass(frozen=True)
class Augmentation:
    """Augmentation applied identically to start and end (and geometrically to the mask)."""

    hflip: float = setting(lo=0.0, hi=1.0)  # probability
    vflip: float = setting(lo=0.0, hi=1.0)
    brightness: float = setting(lo=0.0, hi=1.0)  # gain in [1 - b, 1 + b]
    contrast: float = setting(lo=0.0, hi=1.0)
    saturation: float = setting(lo=0.0, hi=1.0)
    hue_deg: float = setting(lo=0.0, hi=180.0)
    scale: tuple[float, float] = setting(lo=0.0, hi=1.0, lo_open=True, pair=True)  # crop side fraction
    pair_prob: float = setting(lo=0.0, hi=1.0)
    pair_gain: float = setting(lo=0.0, hi=1.0)
    pair_offset: float = setting(lo=0.0, hi=255.0)
    pair_noise: float = setting(lo=0.0, hi=255.0)
    reverse: float = setting(lo=0.0, hi=1.0)  # probability that a removal-style triplet is played backwards

    @classmethod
    def from_config(cls, augment: Mapping[str, Any]) -> "Augmentation":
        """The ``data.augment`` section (every key from ``train/defaults.yaml``), range-checked."""
        return build_section(cls, augment, "data.augment")

    @property
    def zooms(self) -> bool:
        return self.scale != (1.0, 1.0)

    def crop(self, start: np.ndarray, end: np.ndarray, mask: np.ndarray, rng: np.random.Generator):
        """Random square-ish crop of side fraction ``U(scale)`` (full resolution, before resizing)."""
        if not self.zooms:
            return start, end, mask
        frac = float(rng.uniform(*self.scale))
        height, width = mask.shape
        crop_h, crop_w = max(1, int(round(height * frac))), max(1, int(round(width * frac)))
        y0 = int(rng.integers(0, height - crop_h + 1))
        x0 = int(rng.integers(0, width - crop_w + 1))
        window = (slice(y0, y0 + crop_h), slice(x0, x0 + crop_w))
        return start[window], end[window], mask[window]

    def reversed(self, reversible: bool, start: np.ndarray, end: np.ndarray, mask: np.ndarray,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """With probability ``reverse``, a ``reversible`` (removal-style) triplet played backwards: the object leaves the slot
        between START and END, so nothing was placed (an empty target). The place an object leaves is the
        second changed blob of every video-style pair; this teaches the model that only START tells the
        two apart. Draws from ``rng`` only when ``reverse`` > 0 (other configs keep their streams)."""
        if self.reverse <= 0 or not reversible or rng.random() >= self.reverse:
            return start, end, mask
        return end, start, np.zeros_like(mask)

    def photometric(self, start: np.ndarray, end: np.ndarray, mask: np.ndarray, rng: np.random.Generator):
        """Flips and colour jitter with ONE set of parameters for both frames (uint8 (S, S, 3))."""
        if rng.random() < self.hflip:
            start, end, mask = start[:, ::-1], end[:, ::-1], mask[:, ::-1]
        if rng.random() < self.vflip:
            start, end, mask = start[::-1], end[::-1], mask[::-1]
        if self.hue_deg > 0:
            shift = int(round(rng.uniform(-self.hue_deg, self.hue_deg) / 2.0))  # OpenCV hue is 0..179
            start, end = (_shift_hue(im, shift) for im in (start, end))
        gains = []
        if self.brightness > 0:
            gains.append(("b", float(rng.uniform(1 - self.brightness, 1 + self.brightness))))
        if self.contrast > 0:
            gains.append(("c", float(rng.uniform(1 - self.contrast, 1 + self.contrast))))
        if self.saturation > 0:
            gains.append(("s", float(rng.uniform(1 - self.saturation, 1 + self.saturation))))
        if gains:
            # The contrast pivot is the START frame's mean grey so both frames get the same affine map.
            pivot = float(cv2.cvtColor(np.ascontiguousarray(start), cv2.COLOR_RGB2GRAY).mean())
            start, end = (_jitter(im, gains, pivot) for im in (start, end))
        if self.pair_prob > 0 and rng.random() < self.pair_prob:
            # Camera differences between the two frames (exposure, sensor noise): independent per frame.
            start = _camera_jitter(start, self.pair_gain, self.pair_offset, self.pair_noise, rng)
            end = _camera_jitter(end, self.pair_gain, self.pair_offset, self.pair_noise, rng)
        return np.ascontiguousarray(start), np.ascontiguousarray(end), np.ascontiguousarray(mask)


def _shift_hue(image: np.ndarray, shift: int) -> np.ndarray:
    if shift == 0:
        return image
    hsv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2HSV)
    hsv[..., 0] = ((hsv[..., 0].astype(np.int16) + shift) % 180).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def _jitter(image: np.ndarray, gains: list[tuple[str, float]], pivot: float) -> np.ndarray:
    pixels = image.astype(np.float32)
    for kind, gain in gains:
        if kind == "b":
            pixels *= gain
        elif kind == "c":
            pixels = (pixels - pivot) * gain + pivot
        else:
            gray = pixels @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
            pixels = gray[..., None] + (pixels - gray[..., None]) * gain
    return np.clip(pixels + 0.5, 0, 255).astype(np.uint8)


def _camera_jitter(image: np.ndarray, gain: float, offset: float, noise: float, rng: np.random.Generator) -> np.ndarray:
    """x * U(1-gain, 1+gain) + U(-offset, offset) + N(0, noise^2), on uint8 (S, S, 3)."""
    pixels = image.astype(np.float32) * float(rng.uniform(1 - gain, 1 + gain)) + float(rng.uniform(-offset, offset))
    if noise > 0:
        pixels += rng.normal(0.0, noise, size=image.shape).astype(np.float32)
    return np.clip(pixels + 0.5, 0, 255).astype(np.uint8)
