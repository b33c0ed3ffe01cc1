"""Slot-Net's mask snapped to the edges of START: a guided filter of its probability map.

SAM's decoder draws the mask at 4x the token grid from features of one token per patch (16 px of the
model's input): the tiny model's slot edge is a blob about a token wide. The slot's own edge is in
START (a cavity's rim, a seat's outline), so the mask is refined there: the probability map goes through
a guided filter (He, Sun and Tang 2010) with START's colour as the guide, which makes the output locally
an affine function of the guide's colour (edges where START has them) while keeping the map where START is
flat. The radius is in the model's tokens at the scale of the image predicted on (``radius`` x patch x
side / image_size), so a crop, a whole frame and a larger model all get the same filter relative to what
the model resolves.

Measured with the CPU recipe's checkpoint (arrival crop; colour guide, ``eps`` 1e-3): radius 0.5 / 0.75
/ 1.0 / 1.5 tokens read 54.0 / 54.9 / 55.2 / 53.4 on the human start frames of 96 tuning 3-D scenes
(51.0 unrefined) and 64.4 / 64.7 / 64.3 / 61.6 on photographic dev set 2 (61.3 unrefined); a grey guide
read 54.9 / 64.5 at 0.75 tokens. A whole-frame model on whole 640 x 480 frames, where a token is 53 px and
the slot 40, lost a point (11.2 -> 10.1) until the radius was capped at a quarter of the square root of the
mask's area (12.7; docs/results.md).

    settings = RefineSettings.defaults()                       # slotnet/defaults.yaml, section refine
    logits = refined_logits(prediction.logits, start_rgb, settings, token_px)   # token_px: patch x side / image_size
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from slotnet.defaults import DefaultsSection
from slotnet.prediction import sigmoid
from slotnet.sections import setting

if TYPE_CHECKING:
    import argparse

MODES = ("none", "guided")  # refine.mode: the mask as the model gives it, or guided-filtered on START
MIN_PROBABILITY = 0.02  # the filter runs on the box of the pixels above this (grown by its window): elsewhere no slot
LOGIT_CLIP = 1.0e-4  # refined probabilities are kept inside [clip, 1 - clip] before they turn back into logits


@dataclass(frozen=True)
class RefineSettings(DefaultsSection):
    """``refine.*`` keys (slotnet/defaults.yaml)."""

    SECTION = "refine"

    mode: str = setting(choices=MODES)
    radius: float = setting(lo=0.0, hi=8.0)  # the filter's window radius, in the model's tokens
    max_share: float = setting(lo=0.0, hi=4.0)  # ... at most this x the square root of the predicted mask's area
    eps: float = setting(lo=1.0e-8, hi=1.0)  # the filter's regulariser on the guide's variance (colours in [0, 1])


def add_refine_argument(parser: "argparse.ArgumentParser") -> None:
    """``--refine guided|none`` of `slotnet predict` and `slotnet evaluate` (read by :func:`refine_option`)."""
    parser.add_argument("--refine", default=None, choices=MODES,
                        help="guided: Slot-Net's mask snapped to the start image's edges (slotnet/refine.py); none: as the "
                             "model gives it (default slotnet/defaults.yaml's refine.mode, guided)")


def refine_option(mode: str | None) -> RefineSettings | None:
    """The settings of a ``--refine`` value: that mode over slotnet/defaults.yaml's section, None when not given."""
    return None if mode is None else RefineSettings.from_mapping({"mode": mode})


def guided_filter(guide_rgb: np.ndarray, values: np.ndarray, radius: int, eps: float) -> np.ndarray:
    """float32 (H, W) ``values`` filtered with the colour guide RGB uint8 (H, W, 3) in a (2r+1)^2 window."""
    guide = guide_rgb.astype(np.float32) / 255.0
    values = values.astype(np.float32, copy=False)
    window = (2 * radius + 1, 2 * radius + 1)

    def mean(array: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(array, -1, window, borderType=cv2.BORDER_REFLECT)

    mean_guide, mean_values = mean(guide), mean(values)
    covariance = mean(guide * values[..., None]) - mean_guide * mean_values[..., None]
    variance = np.empty(values.shape + (3, 3), np.float32)
    for i in range(3):
        for j in range(i, 3):
            variance[..., i, j] = variance[..., j, i] = mean(guide[..., i] * guide[..., j]) - mean_guide[..., i] * mean_guide[..., j]
    variance += np.float32(eps) * np.eye(3, dtype=np.float32)
    slope = np.linalg.solve(variance, covariance[..., None])[..., 0]
    offset = mean_values - (slope * mean_guide).sum(axis=-1)
    return (mean(slope) * guide).sum(axis=-1) + mean(offset)


def refined_logits(logits: np.ndarray, start_rgb: np.ndarray, settings: RefineSettings, token_px: float) -> np.ndarray:
    """float32 (H, W) logits of a slot predicted on ``start_rgb`` (H, W, 3) -> the refined logits (a new array).

    ``token_px``: the size of one model token in this image's pixels (patch x side / image_size). The radius is
    capped by ``max_share`` x the square root of the predicted mask's area, so a slot a few tokens wide is not
    smoothed away (a whole-frame model's slot of 0.5 % of the frame) and an empty prediction stays empty."""
    if settings.mode == "none":
        return logits
    area = int(np.count_nonzero(logits > 0))
    radius = min(int(round(settings.radius * token_px)), int(round(settings.max_share * area ** 0.5)))
    if radius < 1:
        return logits
    probability = sigmoid(logits)
    rows, cols = np.nonzero(probability > MIN_PROBABILITY)
    out = logits.astype(np.float32, copy=True)
    if not len(rows):
        return out
    height, width = logits.shape
    pad = 2 * radius + 1  # the window of the window: the mean of the slopes reaches this far
    y0, y1 = max(rows.min() - pad, 0), min(rows.max() + 1 + pad, height)
    x0, x1 = max(cols.min() - pad, 0), min(cols.max() + 1 + pad, width)
    filtered = guided_filter(start_rgb[y0:y1, x0:x1], probability[y0:y1, x0:x1], radius, settings.eps)
    filtered = np.clip(filtered, LOGIT_CLIP, 1.0 - LOGIT_CLIP)
    out[y0:y1, x0:x1] = np.log(filtered / (1.0 - filtered))
    return out
