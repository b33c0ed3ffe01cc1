"""The camera's photometric jitter, drawn per frame: exposure gain x white balance and an offset,
Gaussian sensor noise, and the camera's JPEG at a drawn quality (the stored bytes).

Besides the scene light's multiply (handed in), a frame costs two full-frame passes and the JPEG:
the channel gains with the swap to the BGR order the encoder takes (one ``cv2.transform``), then the
noise and offset (one ``addWeighted`` of the frame and a window of a uint8 noise bank).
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
NOISE_BANK_MARGIN = 256  # a frame's noise is a window at a random offset in [0, margin]² of the bank
NOISE_BANK_SCALE = 32  # the bank holds 128 + 32 x standard normals as uint8 (clipped at -4 / +3.97 sigma)
NOISE_BANK_BIAS = 128


@functools.lru_cache(maxsize=2)
def noise_bank(side: int) -> np.ndarray:
    """(side + margin)² x 3 uint8: ``NOISE_BANK_BIAS + NOISE_BANK_SCALE x`` standard normals, rounded
    and saturated, drawn once per process and frame side. uint8 because OpenCV adds two uint8
    arrays with its SIMD code (a uint8 + int16 sum has none)."""
    bank = np.empty((side + NOISE_BANK_MARGIN, side + NOISE_BANK_MARGIN, 3), np.uint8)
    cv2.setRNGSeed(NOISE_BANK_SEED + side)  # cv2's generator: several times faster than numpy's normals
    cv2.randn(bank, (float(NOISE_BANK_BIAS),) * 3, (float(NOISE_BANK_SCALE),) * 3)  # drawn in float, saturated
    bank.setflags(write=False)
    return bank


@dataclass(frozen=True)
class Jitter:
    """One frame's photometric jitter, drawn (``canvas.photometric_jitter``): the per-channel gains
    (exposure gain x white balance) and offset, the sensor noise (its sigma and the bank window)
    and the JPEG quality; ``record`` is what the sample json keeps."""

    gains: tuple[float, float, float]
    offset: float
    noise_sigma: float
    noise_window: tuple[int, int, float]  # (oy, ox, sign): the frame's window in the noise bank
    quality: int
    record: dict[str, Any]


def draw_jitter(seed: int, settings: CameraSettings) -> Jitter:
    """The photometric jitter of the frame with ``seed`` (all of its draws, none of its work)."""
    rng = np.random.default_rng(derive_seed(seed, "photometric_jitter"))
    e, w = settings.jitter_exposure, settings.jitter_white_balance
    gain = float(rng.uniform(1.0 - e, 1.0 + e))
    balance = rng.uniform(1.0 - w, 1.0 + w, 3)
    offset = float(rng.uniform(-6.0, 6.0))
    noise_sigma = float(rng.uniform(0.0, settings.jitter_noise))
    q_lo, q_hi = settings.jitter_jpeg
    quality = int(rng.integers(q_lo, q_hi + 1))
    window = (0, 0, 1.0)
    if noise_sigma > 0:
        oy, ox = (int(v) for v in rng.integers(0, NOISE_BANK_MARGIN + 1, 2))
        window = (oy, ox, 1.0 if rng.random() < 0.5 else -1.0)
    record = {"gain": round(gain, 6), "white_balance": [round(float(b), 6) for b in balance], "offset": round(offset, 6),
              "noise_sigma": round(noise_sigma, 6), "jpeg_quality": quality}
    gains = tuple(float(g) for g in gain * balance)
    return Jitter((gains[0], gains[1], gains[2]), offset, noise_sigma, window, quality, record)


def add_noise_and_offset(image: np.ndarray, jitter: Jitter, in_place: bool = False) -> np.ndarray:
    """``image + offset + sigma x noise``, rounded and saturated, in one pass (uint8 (h, w, 3) -> new,
    or into ``image`` itself with ``in_place``: no fresh 3 MB frame to write)."""
    dst = image if in_place else None
    if jitter.noise_sigma <= 0:
        return cv2.add(image, (jitter.offset,) * 3 + (0.0,), dst=dst)
    h, w = image.shape[:2]
    oy, ox, sign = jitter.noise_window
    window = noise_bank(max(h, w))[oy:oy + h, ox:ox + w]
    weight = sign * jitter.noise_sigma / NOISE_BANK_SCALE
    return cv2.addWeighted(image, 1.0, window, weight, jitter.offset - NOISE_BANK_BIAS * weight, dst=dst)


def photometric_jitter(image: np.ndarray, seed: int, settings: CameraSettings, light: LightGain | None = None,
                       glare: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, Any], bytes]:
    """``canvas.photometric_jitter``, one frame: the scene's ``light`` gain and ``glare`` first (when
    given), then exposure gain x white balance (one per-channel pass), an offset with Gaussian
    sensor noise (one pass: the gained frame saturates before them, as a sensor clips before its
    black level and read noise), and the camera's JPEG at a drawn quality.

    RGB uint8 (h, w, 3) -> the frame before its JPEG (RGB: a channel-reversed view of the BGR frame
    the JPEG was encoded from), the record, and the JPEG bytes (what is stored)."""
    jitter = draw_jitter(seed, settings)
    out = image if light is None else light.apply(image)
    if glare is not None:
        out = cv2.add(out, glare)  # saturating
    bgr = add_noise_and_offset(cv2.transform(out, swapped_gains(jitter.gains)), jitter, in_place=True)  # the transform's own frame
    return bgr[:, :, ::-1], dict(jitter.record), encode_jpeg_bgr(bgr, jitter.quality)


def swapped_gains(gains: tuple[float, float, float]) -> np.ndarray:
    """(3, 3) float32 for ``cv2.transform``: RGB in, each channel times its gain, BGR out (the order
    the JPEG encoder takes) in one pass (a multiply by a scalar triple is 10x slower in OpenCV)."""
    matrix = np.zeros((3, 3), np.float32)
    matrix[[2, 1, 0], [0, 1, 2]] = gains
    return matrix
