"""Camera effects: what turns a rendered scene into a photograph, and what changes between two shots.

Shared by the start and end frames of a sample (the same camera, the same scene light): a smooth
illumination field, vignetting, defocus. Per frame (a real camera re-meters every shot): exposure
gain, white balance, sensor noise (read + shot), JPEG quality; in the video style also a small
change of the scene light and a sub-pixel camera shake of the start frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from slotnet.imageio import encode_jpeg


@dataclass
class SceneLight:
    """Shared by both frames: illumination gradient and blob, vignetting, defocus (render px)."""

    gradient: float
    gradient_angle: float
    blob_gain: float
    blob_centre: tuple[float, float]
    blob_radius: float
    vignette: float
    defocus_sigma: float

    @classmethod
    def sample(cls, rng: np.random.Generator) -> SceneLight:
        return cls(gradient=float(rng.uniform(0.0, 0.35)), gradient_angle=float(rng.uniform(0, 2 * math.pi)),
                   blob_gain=float(rng.uniform(-0.15, 0.25)), blob_centre=(float(rng.uniform(0, 1)), float(rng.uniform(0, 1))),
                   blob_radius=float(rng.uniform(0.3, 0.8)), vignette=float(rng.uniform(0.0, 0.3)),
                   defocus_sigma=float(rng.choice([0.0, rng.uniform(0.3, 1.4)], p=[0.4, 0.6])))

    def field(self, size: int) -> np.ndarray:
        """(size, size) float32 multiplicative light."""
        yy, xx = (np.mgrid[0:size, 0:size].astype(np.float32) + 0.5) / size
        ramp = (xx - 0.5) * math.cos(self.gradient_angle) + (yy - 0.5) * math.sin(self.gradient_angle)
        r2 = (xx - self.blob_centre[0]) ** 2 + (yy - self.blob_centre[1]) ** 2
        light = 1.0 + self.gradient * ramp + self.blob_gain * np.exp(-r2 / (2 * self.blob_radius ** 2))
        vig = 1.0 - self.vignette * ((xx - 0.5) ** 2 + (yy - 0.5) ** 2) * 2.0
        return (light * vig).astype(np.float32)


@dataclass
class Shot:
    """One frame's camera state. ``shift`` in output pixels; ``relight`` a low-frequency light ratio."""

    gain: float
    white_balance: tuple[float, float, float]
    read_noise: float
    shot_noise: float
    jpeg_quality: int
    shift: tuple[float, float] = (0.0, 0.0)
    relight: tuple[float, float, float] = (0.0, 0.0, 0.0)  # amplitude, angle, unused
    seed: int = 0
    extra: dict[str, float] = field(default_factory=dict)

    @classmethod
    def sample(cls, rng: np.random.Generator, gain_sigma: float, wb_sigma: float, jpeg: tuple[int, int],
               shake_px: float = 0.0, relight: float = 0.0) -> Shot:
        wb = np.exp(rng.normal(0, wb_sigma, 3))
        wb = wb / wb[1]  # white balance moves red and blue against green
        shake = (float(rng.uniform(-shake_px, shake_px)), float(rng.uniform(-shake_px, shake_px))) if shake_px else (0.0, 0.0)
        return cls(gain=float(np.exp(rng.normal(0, gain_sigma))), white_balance=(float(wb[0]), 1.0, float(wb[2])),
                   read_noise=float(rng.uniform(0.6, 2.5)) / 255.0, shot_noise=float(rng.uniform(0.0, 0.012)),
                   jpeg_quality=int(rng.integers(jpeg[0], jpeg[1] + 1)), shift=shake,
                   relight=(float(rng.uniform(-relight, relight)), float(rng.uniform(0, 2 * math.pi)), 0.0),
                   seed=int(rng.integers(0, 2 ** 31)))

    def describe(self) -> dict[str, float]:
        return {"gain": round(self.gain, 4), "white_balance": [round(v, 4) for v in self.white_balance],
                "read_noise": round(self.read_noise * 255, 3), "shot_noise": round(self.shot_noise, 4),
                "jpeg_quality": self.jpeg_quality, "shift_px": [round(v, 3) for v in self.shift],
                "relight": round(self.relight[0], 4)}


def develop(render: np.ndarray, light: SceneLight, shot: Shot, out_size: int) -> tuple[np.ndarray, bytes]:
    """Rendered (N, N, 3) float32 [0, 1] scene -> (decoded RGB uint8 (S, S, 3), its JPEG bytes)."""
    n = render.shape[0]
    img = render * light.field(n)[..., None]
    if shot.relight[0]:
        yy, xx = (np.mgrid[0:n, 0:n].astype(np.float32) + 0.5) / n
        ramp = (xx - 0.5) * math.cos(shot.relight[1]) + (yy - 0.5) * math.sin(shot.relight[1])
        img = img * (1.0 + shot.relight[0] * 2.0 * ramp)[..., None]
    img = img * (shot.gain * np.array(shot.white_balance, np.float32))
    if light.defocus_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), light.defocus_sigma)
    img = cv2.resize(img, (out_size, out_size), interpolation=cv2.INTER_AREA)
    if shot.shift != (0.0, 0.0):
        M = np.array([[1, 0, shot.shift[0]], [0, 1, shot.shift[1]]], np.float64)
        img = cv2.warpAffine(img, M, (out_size, out_size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
    rng = np.random.default_rng(shot.seed)
    sigma = np.sqrt(shot.read_noise ** 2 + shot.shot_noise * np.clip(img, 0, 1) / 255.0 * 8.0)
    img = img + rng.standard_normal(img.shape).astype(np.float32) * sigma.astype(np.float32)
    rgb = np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8)
    data = encode_jpeg(rgb, shot.jpeg_quality)
    decoded = cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    return decoded, data
