"""Where the pick object arrived, told from where it left, with the RGB start/end pair alone.

In a video-style pair (the object elsewhere in the start frame) the start/end change has two regions:
the object's start place and the slot it went to. Their contents swap between the frames: the object
is in START at its start place and in END in the slot, the bare table and the empty slot are in the
other two. So START at the departure looks like END at the arrival (the same object), while START at
the arrival (an empty slot) need not look like END at the departure (bare table). The colour
histograms of the two cross pairs (Lab, 6 x 8 x 8 bins, intersection; END brought to START's
exposure first) say which region is which.

A Slot-Net model that cannot tell the two apart marks both (measured: on the 3-D benchmark's human
frames the CPU recipe's slot covers both in most scenes). :func:`departure_to_drop` gives the
departure region to take off its mask, but only where the model put at least ``both_share`` of its
slot in each region: where it chose one itself, it is left alone (``FramedSlotNet(select="arrival")``,
``slotnet predict --select arrival``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from slotnet.framing import OUTSIDE_LOGIT, FramingSettings, change_regions, defaults_section, exposure_gain
from slotnet.sections import setting

SELECTS = ("all", "arrival")  # the predicted slot as the model gives it, or with the departure taken off
HISTOGRAM_BINS = [6, 8, 8]  # L*, a*, b*: lightness coarser (the two frames' light differs)


@dataclass(frozen=True)
class ArrivalSettings:
    """``arrival.*`` keys (slotnet/defaults.yaml)."""

    both_share: float = setting(lo=0.0, hi=0.5)  # the departure is dropped only when the slot has this share in each region
    grow: float = setting(lo=0.0, hi=0.1)  # a region reaches this share of the frame's long side past its changed pixels

    @classmethod
    def defaults(cls) -> "ArrivalSettings":
        return cls.from_mapping({})

    @classmethod
    def from_mapping(cls, given: dict[str, Any]) -> "ArrivalSettings":
        """``arrival`` keys of ``given`` over slotnet/defaults.yaml's; one-line :class:`UserError` on a bad value."""
        return defaults_section(cls, "arrival", given)


@dataclass(frozen=True)
class Regions:
    """The two largest changed regions of a pair, told apart: bool (H, W) masks, and the histogram
    evidence (> 0: ``arrival`` is the arrival; its size says how clearly)."""

    arrival: np.ndarray
    departure: np.ndarray
    evidence: float


def _histogram(lab: np.ndarray, region: np.ndarray) -> np.ndarray:
    counts = cv2.calcHist([lab], [0, 1, 2], region.view(np.uint8), HISTOGRAM_BINS, [0, 256, 0, 256, 0, 256])
    return cv2.normalize(counts, None, 1.0, 0.0, cv2.NORM_L1)


def _alike(a: np.ndarray, b: np.ndarray) -> float:
    return float(cv2.compareHist(a, b, cv2.HISTCMP_INTERSECT))


def arrival_regions(start: np.ndarray, end: np.ndarray, framing: FramingSettings) -> Regions | None:
    """The arrival and departure among the two largest changed regions of an RGB uint8 pair
    (:func:`slotnet.framing.change_regions`); None when fewer than two regions changed."""
    labels, kept = change_regions(start, end, framing)
    if len(kept) < 2:
        return None
    first, second = (labels == kept[0, -1]), (labels == kept[1, -1])
    matched_end = np.clip(end.astype(np.float32) * exposure_gain(start, end), 0, 255).astype(np.uint8)
    lab_start = cv2.cvtColor(start, cv2.COLOR_RGB2LAB)
    lab_end = cv2.cvtColor(matched_end, cv2.COLOR_RGB2LAB)
    # the object left the first region for the second: START there looks like END here
    into_second = _alike(_histogram(lab_start, first), _histogram(lab_end, second))
    into_first = _alike(_histogram(lab_start, second), _histogram(lab_end, first))
    evidence = into_second - into_first
    if evidence > 0:
        return Regions(second, first, evidence)
    return Regions(first, second, -evidence)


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
        self.last_dropped: list[bool] = []

    def predict(self, start_rgb: np.ndarray, end_rgb: np.ndarray, dtype: Any = None):  # -> SlotPrediction
        return self.predict_batch([start_rgb], [end_rgb], dtype=dtype)[0]

    def predict_batch(self, starts: Any, ends: Any, dtype: Any = None, batch_size: int | None = None) -> list:
        from slotnet.model import prediction_from_logits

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
