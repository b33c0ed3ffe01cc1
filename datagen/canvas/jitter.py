"""The camera's photometric jitter, drawn per frame: exposure gain x white balance and an offset,
Gaussian sensor noise, and the camera's JPEG at a drawn quality (the stored bytes).

Besides the scene light's multiply (handed in), a frame costs three cheap full-frame passes and the
JPEG: the channel gains and the offset with the swap to the BGR order the encoder takes (one
``cv2.transform``), then the sensor noise as one saturating uint8 add and one subtract of its
positive and negative parts, windows of a per-process bank. A uint8 add is several times faster
than ``addWeighted``'s float path: the noise's sigma is drawn on a grid of :data:`NOISE_SIGMA_STEP`
grey levels, one bank per sigma.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from datagen.canvas.camera import LightGain
from datagen.canvas.settings import CameraSettings
from slotnet.imageio import encode_jpeg_bgr
from slotnet.seeding import derive_seed

NOISE_BANK_SEED = 0x5E25  # the sensor-noise bank is the same in every process and run
NOISE_BANK_MARGIN = 256  # a window is at a random offset in [0, margin]² of the bank
NOISE_CLIP_SIGMA = 4.0  # the bank's normals are clipped at +-4 sigma
NOISE_SIGMA_STEP = 0.25  # grey levels: the drawn sigma is rounded to this grid (one bank per value)


def noise_bank_side(height: int, width: int) -> int:
    """The side of the noise bank of an (height, width) frame: a quadrant of it, plus the margin.
    Each quadrant of a frame takes its own window, so the bank is a quarter of the frame's size."""
    return -(-max(height, width) // 2) + NOISE_BANK_MARGIN


@functools.lru_cache(maxsize=2)
def noise_normals(side: int) -> np.ndarray:
    """(side, side, 3) float32 standard normals clipped at :data:`NOISE_CLIP_SIGMA`, drawn once per
    process and side (cv2's generator, seeded: several times faster than numpy's normals)."""
    normals = np.empty((side, side, 3), np.float32)
    cv2.setRNGSeed(NOISE_BANK_SEED + side)
    cv2.randn(normals, (0.0,) * 3, (1.0,) * 3)
    np.clip(normals, -NOISE_CLIP_SIGMA, NOISE_CLIP_SIGMA, out=normals)
    normals.setflags(write=False)
    return normals


@functools.lru_cache(maxsize=24)
def noise_bank(side: int, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """The sensor noise ``round(sigma x normals)`` of :func:`noise_normals` as its positive and its
    negative part, two (side, side, 3) uint8 arrays (at most one of them non-zero per value), so
    that ``subtract(add(frame, positive), negative)`` is the frame plus the noise, saturated once."""
    noise = np.rint(noise_normals(side) * np.float32(sigma))
    positive = np.clip(noise, 0, 255).astype(np.uint8)
    negative = np.clip(-noise, 0, 255).astype(np.uint8)
    positive.setflags(write=False)
    negative.setflags(write=False)
    return positive, negative


def quadrants(height: int, width: int) -> list[tuple[int, int, int, int]]:
    """(y0, y1, x0, x1) of the four quadrants of a frame (the noise's windows)."""
    ys, xs = (0, height // 2, height), (0, width // 2, width)
    return [(ys[i], ys[i + 1], xs[j], xs[j + 1]) for i in range(2) for j in range(2)]


@dataclass(frozen=True)
class Jitter:
    """One frame's photometric jitter, drawn (``canvas.photometric_jitter``): the per-channel gains
    (exposure gain x white balance) and offset, the sensor noise (its sigma and the bank window)
    and the JPEG quality; ``record`` is what the sample json keeps."""

    gains: tuple[float, float, float]
    offset: float
    noise_sigma: float  # on the NOISE_SIGMA_STEP grid
    noise_windows: tuple[tuple[int, int], ...]  # (oy, ox) of each quadrant's window in the noise bank
    noise_sign: float  # -1: the bank's negative part is added
    quality: int
    record: dict[str, Any]


def draw_jitter(seed: int, settings: CameraSettings) -> Jitter:
    """The photometric jitter of the frame with ``seed`` (all of its draws, none of its work)."""
    rng = np.random.default_rng(derive_seed(seed, "photometric_jitter"))
    e, w = settings.jitter_exposure, settings.jitter_white_balance
    gain = float(rng.uniform(1.0 - e, 1.0 + e))
    balance = rng.uniform(1.0 - w, 1.0 + w, 3)
    offset = float(rng.uniform(-6.0, 6.0))
    # to the nearest point of the grid, never past the configured maximum
    drawn = float(rng.uniform(0.0, settings.jitter_noise))
    noise_sigma = round(min(NOISE_SIGMA_STEP * round(drawn / NOISE_SIGMA_STEP), settings.jitter_noise), 6)
    q_lo, q_hi = settings.jitter_jpeg
    quality = int(rng.integers(q_lo, q_hi + 1))
    windows: tuple[tuple[int, int], ...] = ()
    sign = 1.0
    if noise_sigma > 0:
        offsets = rng.integers(0, NOISE_BANK_MARGIN + 1, (4, 2))
        windows = tuple((int(oy), int(ox)) for oy, ox in offsets)
        sign = 1.0 if rng.random() < 0.5 else -1.0
    record = {"gain": round(gain, 6), "white_balance": [round(float(b), 6) for b in balance], "offset": round(offset, 6),
              "noise_sigma": round(noise_sigma, 6), "jpeg_quality": quality}
    gains = tuple(float(g) for g in gain * balance)
    return Jitter((gains[0], gains[1], gains[2]), offset, noise_sigma, windows, sign, quality, record)


def add_noise(image: np.ndarray, jitter: Jitter) -> np.ndarray:
    """``image + sigma x noise``, saturated, in place (uint8 (h, w, 3)): per quadrant, a saturating
    add of the bank's positive part and a subtract of its negative part (the parts swap for
    ``noise_sign`` -1), each quadrant from its own window of the bank."""
    if jitter.noise_sigma <= 0:
        return image
    h, w = image.shape[:2]
    positive, negative = noise_bank(noise_bank_side(h, w), jitter.noise_sigma)
    if jitter.noise_sign < 0:
        positive, negative = negative, positive
    for (y0, y1, x0, x1), (oy, ox) in zip(quadrants(h, w), jitter.noise_windows, strict=True):
        part = image[y0:y1, x0:x1]
        window = (slice(oy, oy + y1 - y0), slice(ox, ox + x1 - x0))
        cv2.add(part, positive[window], dst=part)
        cv2.subtract(part, negative[window], dst=part)
    return image


def photometric_jitter(image: np.ndarray, seed: int, settings: CameraSettings, light: LightGain | None = None,
                       glare: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, Any], bytes]:
    """``canvas.photometric_jitter``, one frame: the scene's ``light`` gain and ``glare`` first (when
    given), then exposure gain x white balance and the offset (one per-channel pass, rounded and
    saturated), Gaussian sensor noise (saturated again), and the camera's JPEG at a drawn quality.

    RGB uint8 (h, w, 3) -> the frame before its JPEG (RGB: a channel-reversed view of the BGR frame
    the JPEG was encoded from), the record, and the JPEG bytes (what is stored)."""
    jitter = draw_jitter(seed, settings)
    out = image if light is None else light.apply(image)
    if glare is not None:
        out = cv2.add(out, glare)  # saturating
    bgr = add_noise(cv2.transform(out, swapped_gains(jitter.gains, jitter.offset)), jitter)  # the transform's own frame
    return bgr[:, :, ::-1], dict(jitter.record), encode_jpeg_bgr(bgr, jitter.quality)


def swapped_gains(gains: tuple[float, float, float], offset: float = 0.0) -> np.ndarray:
    """(3, 4) float32 for ``cv2.transform``: RGB in, each channel times its gain plus ``offset``, BGR
    out (the order the JPEG encoder takes) in one pass (a multiply by a scalar triple is 10x slower
    in OpenCV)."""
    matrix = np.zeros((3, 4), np.float32)
    matrix[[2, 1, 0], [0, 1, 2]] = gains
    matrix[:, 3] = offset
    return matrix
