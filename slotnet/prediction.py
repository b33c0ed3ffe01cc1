"""One Slot-Net prediction (mask, score, logits at the input's size), apart from the model so that the
wrappers around it (framing, refinement, arrival select) build predictions without importing torch."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SlotPrediction:
    """One prediction at the input's own size.

    ``mask`` bool (H, W): logits > 0. ``score``: the mean sigmoid probability over the predicted
    mask pixels (0.0 for an empty mask) - a confidence, not SAM's IoU-head estimate (that head is
    not trained in Slot-Net). ``logits`` float32 (H, W).
    """

    mask: np.ndarray
    score: float
    logits: np.ndarray


def prediction_from_logits(logits: np.ndarray) -> SlotPrediction:
    """float (H, W) logits -> SlotPrediction (mask = logits > 0, score = mean probability in the mask)."""
    mask = logits > 0
    if mask.any():
        probability = 1.0 / (1.0 + np.exp(-logits[mask].astype(np.float64)))
        score = float(probability.mean())
    else:
        score = 0.0
    return SlotPrediction(mask=mask, score=score, logits=logits.astype(np.float32, copy=False))


def sigmoid(logits: np.ndarray) -> np.ndarray:
    """float32 probabilities of logits, clipped at +-60 first (no overflow for the -1e4 pasted outside a crop)."""
    return 1.0 / (1.0 + np.exp(-np.clip(logits.astype(np.float32, copy=False), -60.0, 60.0)))
