"""The predicted slot taken off the object's start place.

In a video-style pair (the object elsewhere in the start frame) the start/end change has two regions,
the object's start place and the slot it went to; :func:`slotnet.framing.arrival_regions` tells them
apart from the RGB pair (START at the departure looks like END at the arrival). A Slot-Net model that
cannot tell them apart marks both (measured: on the 3-D benchmark's human frames the CPU recipe's slot
covers both in half the scenes). :func:`departure_to_drop` gives the departure region to take off its
mask, but only where the model put at least ``both_share`` of its slot in each region: where it chose
one itself, it is left alone (:class:`ArrivalSelect`, ``slotnet predict --select arrival``). The crop
around the arrival region alone (``--crop arrival``, :mod:`slotnet.framing`) keeps most of the start
place out of the model's view in the first place.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from slotnet.defaults import DefaultsSection
from slotnet.framing import OUTSIDE_LOGIT, FramingSettings, arrival_regions
from slotnet.prediction import prediction_from_logits
from slotnet.sections import setting

SELECTS = ("all", "arrival")  # the predicted slot as the model gives it, or with the departure taken off


@dataclass(frozen=True)
class ArrivalSettings(DefaultsSection):
    """``arrival.*`` keys (slotnet/defaults.yaml)."""

    SECTION = "arrival"

    both_share: float = setting(lo=0.0, hi=0.5)  # the departure is dropped only when the slot has this share in each region
    grow: float = setting(lo=0.0, hi=0.1)  # a region reaches this share of the frame's long side past its changed pixels


def grown(region: np.ndarray, settings: ArrivalSettings) -> np.ndarray:
    """``region`` with the pixels within ``grow`` x the frame's long side of it (a disc)."""
    radius = int(round(settings.grow * max(region.shape)))
    if radius <= 0:
        return region
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(region.view(np.uint8), disc) > 0


def departure_to_drop(slot: np.ndarray, start: np.ndarray, end: np.ndarray, framing: FramingSettings,
                      settings: ArrivalSettings) -> np.ndarray | None:
    """Bool (H, W): the (grown) departure region to take off the predicted ``slot`` of this pair, or None
    (fewer than two changed regions, or the slot has under ``both_share`` of its pixels in one of them)."""
    total = int(slot.sum())
    if not total:
        return None
    regions = arrival_regions(start, end, framing)
    if regions is None:
        return None
    arrival, departure = grown(regions.arrival, settings), grown(regions.departure, settings)
    shares = [int((slot & region).sum()) / total for region in (arrival, departure)]
    if min(shares) < settings.both_share:
        return None
    return departure & ~arrival


class ArrivalSelect:
    """A Slot-Net model (a :class:`slotnet.model.SlotNet` or a :class:`slotnet.framing.FramedSlotNet`) whose
    predicted slot is taken off the object's start place (:func:`departure_to_drop`); ``predict`` /
    ``predict_batch`` take and return what the wrapped model's do, so it stands where a model does.
    ``last_dropped`` says, for each pair of the latest call, whether a departure region was taken off."""

    def __init__(self, model: Any, framing: FramingSettings | None = None, settings: ArrivalSettings | None = None) -> None:
        self.model = model
        self.framing = framing or getattr(model, "settings", None) or FramingSettings.defaults()
        self.settings = settings or ArrivalSettings.defaults()
        self.prompt = model.prompt
        self.image_size = model.image_size
        self.crop = getattr(model, "crop", "none")  # the wrapped model's crop (slotnet evaluate names it)
        self.last_dropped: list[bool] = []

    def predict(self, start_rgb: np.ndarray, end_rgb: np.ndarray, dtype: Any = None):  # -> SlotPrediction
        return self.predict_batch([start_rgb], [end_rgb], dtype=dtype)[0]

    def predict_batch(self, starts: Any, ends: Any, dtype: Any = None, batch_size: int | None = None) -> list:
        predictions = self.model.predict_batch(starts, ends, dtype=dtype, batch_size=batch_size)
        out, dropped = [], []
        for start, end, prediction in zip(starts, ends, predictions, strict=True):
            drop = departure_to_drop(prediction.mask, start, end, self.framing, self.settings)
            dropped.append(drop is not None)
            if drop is None:
                out.append(prediction)
                continue
            logits = prediction.logits.astype(np.float32, copy=True)
            logits[drop] = OUTSIDE_LOGIT
            out.append(prediction_from_logits(logits))
        self.last_dropped = dropped
        return out
