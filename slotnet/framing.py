"""Frame a start/end pair for Slot-Net: crop it around where the two frames differ, predict, paste back.

Slot-Net is trained on canvases where the placement object covers 15-80 % of the frame; a camera
frame of a table shows the tray small (slots ~0.5 % of it), too few cells of the tiny model's logit
grid. As in the paper, the input is framed from the RGB pair alone: the bounding box of the
significant |start - end| change (after a per-channel gain that removes a global exposure / white
balance change, and a small blur against sensor noise), grown by a margin so the tray around it is
in view, squared and clamped to the frame; or a box the user gives. The mask predicted on the crop is
pasted back into the full frame (outside the crop: no slot).

Crop ``arrival`` frames the region the object arrived in alone. In a video-style pair the change has two
regions, the object's start place and the slot it went to, and their contents swap between the frames:
the object is in START at its start place and in END in the slot, the bare table and the empty slot are
in the other two. So START at the departure looks like END at the arrival (the same object), while
START at the arrival (an empty slot) need not look like END at the departure (bare table): the colour
histograms of the two cross pairs (Lab, 6 x 8 x 8 bins, intersection; END brought to START's exposure
first) say which region is which (:func:`arrival_regions`). With one changed region, that region.

The histograms cannot tell the two regions apart where both cross pairs look alike: an object moved from
one slot to another (an empty cavity on both sides), or a removal-style pair whose second region is a
shadow or a camera shift. So :class:`FramedSlotNet` lets the model vote (``framing.vote``): it predicts
on the crop around each of the two regions, and the region with the larger share of the predicted
probability inside it, plus ``vote`` x the histogram evidence, is the arrival (one extra forward pass
for such a pair; ``frame_box``, which training's crops use, keeps the histograms alone).

    settings = FramingSettings.defaults()                 # slotnet/defaults.yaml, section framing
    framed = FramedSlotNet(model, "change", settings)     # or "arrival", "none", a box (x0, y0, x1, y1)
    prediction = framed.predict(start, end)               # SlotPrediction at the full frame's size
    box = framed.last_boxes[0]                            # the crop it used
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from slotnet.defaults import DefaultsSection
from slotnet.errors import UserError
from slotnet.prediction import prediction_from_logits, sigmoid
from slotnet.refine import RefineSettings, refined_logits
from slotnet.sections import setting

MODES = ("none", "change", "arrival")  # the crop: the whole frame, around the change, or around where the object arrived
HISTOGRAM_BINS = [6, 8, 8]  # L*, a*, b* of arrival_regions: lightness coarser (the two frames' light differs)
OUTSIDE_LOGIT = -1.0e4  # the logit pasted outside the crop (sigmoid 0: no slot there)
Box = tuple[int, int, int, int]  # x0, y0, x1, y1 in pixels, x1 / y1 exclusive


@dataclass(frozen=True)
class FramingSettings(DefaultsSection):
    """How the change box is found and grown into the crop (``framing.*`` keys)."""

    SECTION = "framing"

    threshold: float = setting(lo=0.0, hi=255.0)  # a pixel changed: its largest channel difference exceeds this
    relative: float = setting(lo=0.0, hi=1.0)  # ... and this share of the frame's largest difference
    blur: float = setting(lo=0.0, hi=0.05)  # Gaussian sigma of the difference, share of the frame's long side
    keep: float = setting(lo=0.0, hi=1.0)  # changed regions smaller than this share of the largest are noise
    margin: float = setting(lo=0.0, hi=4.0)  # the box grows by this x its long side on every side
    arrival_margin: float = setting(lo=0.0, hi=4.0)  # ... the arrival region's box (crop ``arrival``) by this
    min_side: float = setting(lo=0.0, hi=1.0)  # the crop's side is at least this share of the frame's short side
    # crop ``arrival`` with two changed regions in FramedSlotNet: the model's share of the predicted probability in
    # each region + this x the histogram evidence picks the arrival; null: the histograms alone
    vote: float | None = setting(lo=0.0, hi=100.0, nullable=True)


def parse_crop(text: str) -> str | Box:
    """``auto`` (the crop the model was trained on) | ``none`` | ``change`` | ``arrival`` | ``X0,Y0,X1,Y1`` (a
    pixel box, x1 / y1 exclusive) -> the mode or the box."""
    if text in MODES or text == "auto":
        return text
    parts = text.split(",")
    try:
        values = [int(part) for part in parts]
    except ValueError:
        values = []
    if len(values) != 4 or values[0] < 0 or values[1] < 0 or values[2] <= values[0] or values[3] <= values[1]:
        raise UserError(f"--crop {text}: must be auto, none, change, arrival or X0,Y0,X1,Y1 (integer pixels, 0 <= x0 < x1, "
                        "0 <= y0 < y1)")
    return values[0], values[1], values[2], values[3]


def exposure_gain(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(3,) float: the per-channel gain that brings ``end``'s exposure and white balance to ``start``'s
    (the ratio of their medians, float32: most of a frame is unchanged)."""
    a, b = (np.asarray(f).reshape(-1, 3).astype(np.float32, copy=False) for f in (start, end))
    return np.median(a, axis=0) / np.maximum(np.median(b, axis=0), np.float32(1.0))


def change_mask(start: np.ndarray, end: np.ndarray, settings: FramingSettings, gain: np.ndarray | None = None) -> np.ndarray:
    """Bool (H, W): where start and end differ significantly (see the module docstring); ``gain``: their
    :func:`exposure_gain` when the caller has it already."""
    a, b = start.astype(np.float32), end.astype(np.float32)
    diff = np.abs(a - b * (exposure_gain(a, b) if gain is None else gain)).max(axis=2)
    sigma = settings.blur * max(diff.shape)
    if sigma > 0:
        diff = cv2.GaussianBlur(diff, (0, 0), sigma)
    return diff > max(settings.threshold, settings.relative * float(diff.max()))


def change_regions(start: np.ndarray, end: np.ndarray, settings: FramingSettings,
                   gain: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(labels, kept): the changed regions' int32 labels (H, W) and the ``cv2.connectedComponentsWithStats``
    rows of those at least ``keep`` x the largest, largest first, their label in an appended last column
    ((0, 6) when nothing changed). ``gain``: as :func:`change_mask`'s."""
    changed = change_mask(start, end, settings, gain).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(changed, connectivity=8)
    rows = np.concatenate([stats, np.arange(count, dtype=stats.dtype)[:, None]], axis=1)[1:]
    if not len(rows):
        return labels, rows
    areas = rows[:, cv2.CC_STAT_AREA]
    kept = rows[areas >= settings.keep * areas.max()]
    return labels, kept[np.argsort(-kept[:, cv2.CC_STAT_AREA], kind="stable")]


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
    (:func:`change_regions`); None when fewer than two regions changed."""
    gain = exposure_gain(start, end)  # once: the change mask and the histograms both use it
    return _told_apart(start, end, *change_regions(start, end, framing, gain), gain)


def _told_apart(start: np.ndarray, end: np.ndarray, labels: np.ndarray, kept: np.ndarray,
                gain: np.ndarray) -> Regions | None:
    if len(kept) < 2:
        return None
    first, second = (labels == kept[0, -1]), (labels == kept[1, -1])
    matched_end = np.clip(end.astype(np.float32) * gain, 0, 255).astype(np.uint8)
    lab_start = cv2.cvtColor(start, cv2.COLOR_RGB2LAB)
    lab_end = cv2.cvtColor(matched_end, cv2.COLOR_RGB2LAB)
    # the object left the first region for the second: START there looks like END here
    into_second = _alike(_histogram(lab_start, first), _histogram(lab_end, second))
    into_first = _alike(_histogram(lab_start, second), _histogram(lab_end, first))
    evidence = into_second - into_first
    if evidence > 0:
        return Regions(second, first, evidence)
    return Regions(first, second, -evidence)


def arrival_region(start: np.ndarray, end: np.ndarray, settings: FramingSettings) -> np.ndarray | None:
    """Bool (H, W): the changed region the object arrived in (:func:`arrival_regions`), the largest changed
    region when only one changed, or None when nothing changed."""
    candidates = arrival_candidates(start, end, settings)
    return None if candidates is None else candidates.regions[0]


def region_box(region: np.ndarray) -> Box:
    """The bounding box of a bool (H, W) region."""
    x, y, w, h = cv2.boundingRect(region.view(np.uint8))
    return x, y, x + w, y + h


@dataclass(frozen=True)
class Candidates:
    """The crops ``crop arrival`` may take: first the arrival's (the histograms' choice, or the one changed
    region), then, where two regions changed, the departure's; the regions they are around, and the
    histograms' evidence for the first (0 with one region)."""

    boxes: tuple[Box, ...]
    regions: tuple[np.ndarray, ...]
    evidence: float


def arrival_candidates(start: np.ndarray, end: np.ndarray, settings: FramingSettings) -> Candidates | None:
    """The crops around the arrival and, where two regions changed, the departure (:func:`arrival_regions`),
    each grown by ``arrival_margin``; None when nothing changed."""
    gain = exposure_gain(start, end)
    labels, kept = change_regions(start, end, settings, gain)
    if not len(kept):
        return None
    told = _told_apart(start, end, labels, kept, gain)
    regions = (labels == kept[0, -1],) if told is None else (told.arrival, told.departure)
    around = replace(settings, margin=settings.arrival_margin)
    boxes = tuple(crop_box(region_box(region), start.shape[:2], around) for region in regions)
    return Candidates(boxes, regions, 0.0 if told is None else told.evidence)


def arrival_crop(candidates: Candidates | None, shape: tuple[int, ...]) -> Box:
    """The crop ``crop arrival`` takes before any vote: the first candidate's, or the whole (H, W, ...) frame
    when nothing changed (``candidates`` None)."""
    return (0, 0, shape[1], shape[0]) if candidates is None else candidates.boxes[0]


def vote_scores(candidates: Candidates, probabilities: Sequence[np.ndarray], weight: float) -> np.ndarray:
    """(2,) the vote of each candidate: its share of the predicted probability that lies in its own region
    (grown by 1 % of the frame's long side; ``probabilities``: each crop's sigmoid, at its crop's size),
    plus ``weight`` x the histogram evidence (+ for the histograms' arrival, - for the other)."""
    height, width = candidates.regions[0].shape
    grow = max(1, int(round(0.01 * max(height, width))))
    kernel = np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)
    mass = np.zeros(2)
    for index, (box, region, probability) in enumerate(zip(candidates.boxes, candidates.regions, probabilities, strict=True)):
        inside = cv2.dilate(cut(box, region.view(np.uint8))[0], kernel) > 0
        mass[index] = float(probability[inside].sum())
    share = mass / mass.sum() if mass.sum() > 0 else np.full(2, 0.5)
    return share + weight * candidates.evidence * np.array([1.0, -1.0])


def change_box(start: np.ndarray, end: np.ndarray, settings: FramingSettings) -> Box | None:
    """The bounding box of the changed regions that are at least ``keep`` x the largest; None when nothing changed."""
    _, kept = change_regions(start, end, settings)
    if not len(kept):
        return None
    x0, y0 = kept[:, cv2.CC_STAT_LEFT], kept[:, cv2.CC_STAT_TOP]
    x1, y1 = x0 + kept[:, cv2.CC_STAT_WIDTH], y0 + kept[:, cv2.CC_STAT_HEIGHT]
    return int(x0.min()), int(y0.min()), int(x1.max()), int(y1.max())


def _span(center: float, side: int, limit: int) -> tuple[int, int]:
    """[lo, lo + side) centred on ``center``, shifted into [0, limit) (the whole range when side >= limit)."""
    if side >= limit:
        return 0, limit
    lo = int(round(center - side / 2))
    lo = min(max(lo, 0), limit - side)
    return lo, lo + side


def crop_box(box: Box, shape: tuple[int, int], settings: FramingSettings) -> Box:
    """``box`` grown by the margin, squared (at least ``min_side``) and clamped to a frame of ``shape`` (H, W).

    Where the square is larger than the frame along an axis, the crop takes the whole frame along it."""
    height, width = shape
    x0, y0, x1, y1 = box
    long_side = max(x1 - x0, y1 - y0)
    side = int(round(long_side * (1 + 2 * settings.margin)))
    side = max(side, int(round(settings.min_side * min(height, width))), 1)
    cx0, cx1 = _span((x0 + x1) / 2, side, width)
    cy0, cy1 = _span((y0 + y1) / 2, side, height)
    return cx0, cy0, cx1, cy1


def clamp_box(box: Box, shape: tuple[int, int]) -> Box:
    """A user box cut to the frame; :class:`UserError` when nothing of it is inside."""
    height, width = shape
    x0, y0, x1, y1 = max(box[0], 0), max(box[1], 0), min(box[2], width), min(box[3], height)
    if x1 <= x0 or y1 <= y0:
        raise UserError(f"--crop {','.join(str(v) for v in box)}: outside the {width}x{height} frame")
    return x0, y0, x1, y1


def frame_box(start: np.ndarray, end: np.ndarray, crop: str | Box, settings: FramingSettings) -> Box:
    """The crop of one pair: the whole frame (``none``, or ``change`` / ``arrival`` with nothing changed), around
    the change, around the region the object arrived in (grown by ``arrival_margin``), or the given box."""
    shape = start.shape[:2]
    full = (0, 0, shape[1], shape[0])
    if crop == "none":
        return full
    if crop == "change":
        box = change_box(start, end, settings)
        return full if box is None else crop_box(box, shape, settings)
    if crop == "arrival":
        return arrival_crop(arrival_candidates(start, end, settings), shape)
    if isinstance(crop, tuple):
        return clamp_box(crop, shape)
    raise UserError(f"crop {crop!r}: must be one of {', '.join(MODES)} or a box (x0, y0, x1, y1)")


def cut(box: Box, *arrays: np.ndarray) -> list[np.ndarray]:
    """Each array's ``box`` region (rows y0:y1, columns x0:x1): the crop Slot-Net sees, at training and at inference."""
    x0, y0, x1, y1 = box
    return [a[y0:y1, x0:x1] for a in arrays]


def paste(values: np.ndarray, box: Box, shape: tuple[int, int], outside: Any) -> np.ndarray:
    """``values`` (the crop's h, w) placed at ``box`` in an array of ``shape`` filled with ``outside``."""
    out = np.full(shape, outside, dtype=values.dtype)
    x0, y0, x1, y1 = box
    out[y0:y1, x0:x1] = values
    return out


class FramedSlotNet:
    """A Slot-Net model that predicts on the framed crop of each pair and answers at the full frame's size,
    its mask refined on the crop's START (:mod:`slotnet.refine`; ``refine`` None: slotnet/defaults.yaml's).

    ``predict`` / ``predict_batch`` take and return what :class:`slotnet.model.SlotNet`'s do, so it can
    stand where a model does (``slotnet.evaluate``'s ``(name, model)`` rows, slerp's Slot-Net call);
    ``last_boxes`` holds the crops of the latest call."""

    def __init__(self, model: Any, crop: str | Box = "change", settings: FramingSettings | None = None,
                 refine: RefineSettings | None = None) -> None:
        self.model = model
        self.crop = str(getattr(model, "framing", "none")) if crop == "auto" else crop  # auto: as it was trained
        self.settings = settings or FramingSettings.defaults()
        self.refine = refine or RefineSettings.defaults()
        self.prompt = model.prompt
        self.image_size = model.image_size
        self.last_boxes: list[Box] = []

    def predict(self, start_rgb: np.ndarray, end_rgb: np.ndarray, dtype: Any = None):  # -> SlotPrediction
        return self.predict_batch([start_rgb], [end_rgb], dtype=dtype)[0]

    def predict_batch(self, starts: Sequence[np.ndarray], ends: Sequence[np.ndarray], dtype: Any = None,
                      batch_size: int | None = None) -> list:
        if len(starts) != len(ends):
            raise UserError(f"{len(starts)} start images but {len(ends)} end images")
        for index, (start, end) in enumerate(zip(starts, ends, strict=True)):
            if start.shape != end.shape:
                raise UserError(f"pair {index}: start is {start.shape[1]}x{start.shape[0]} but end is {end.shape[1]}x{end.shape[0]}")
        if self.crop == "arrival":  # the candidates once: the crop, and the departure's crop the model may vote for
            candidates = [arrival_candidates(s, e, self.settings) for s, e in zip(starts, ends, strict=True)]
            boxes = [arrival_crop(c, s.shape) for s, c in zip(starts, candidates, strict=True)]
        else:
            candidates = [None] * len(starts)
            boxes = [frame_box(s, e, self.crop, self.settings) for s, e in zip(starts, ends, strict=True)]
        voting = self.settings.vote is not None
        voted = [(i, c.boxes[1]) for i, c in enumerate(candidates) if voting and c is not None and len(c.boxes) == 2]
        # each pair's crop, and the departure's crop of a pair the model votes on, in one batch
        jobs = [(i, box) for i, box in enumerate(boxes)] + voted
        crops = [cut(box, starts[i], ends[i]) for i, box in jobs]
        predicted = self.model.predict_batch([c[0] for c in crops], [c[1] for c in crops], dtype=dtype, batch_size=batch_size)
        predictions, crops_s = list(predicted[:len(boxes)]), [c[0] for c in crops[:len(boxes)]]
        for (i, box), crop, other in zip(jobs[len(boxes):], crops[len(boxes):], predicted[len(boxes):], strict=True):
            candidate, weight = candidates[i], self.settings.vote
            assert candidate is not None and weight is not None
            scores = vote_scores(candidate, [sigmoid(p.logits) for p in (predictions[i], other)], weight)
            if scores[1] > scores[0]:  # the model says the histograms' departure is the arrival
                boxes[i], predictions[i], crops_s[i] = box, other, crop[0]
        self.last_boxes = boxes
        out = []
        for start, crop_start, box, pred in zip(starts, crops_s, boxes, predictions, strict=True):
            shape = start.shape[:2]
            if self.refine.mode != "none":
                pred = self._refined(pred, crop_start)
            # the wrapped model's own prediction type (slotnet.model.SlotPrediction), at the full frame's size
            out.append(replace(pred, mask=paste(pred.mask, box, shape, False),
                               logits=paste(pred.logits.astype(np.float32), box, shape, np.float32(OUTSIDE_LOGIT))))
        return out

    def _refined(self, prediction: Any, crop_start: np.ndarray) -> Any:
        token_px = self.model.patch_size * max(crop_start.shape[:2]) / self.image_size  # one token, in crop pixels
        logits = refined_logits(prediction.logits, crop_start, self.refine, token_px)
        return prediction if logits is prediction.logits else prediction_from_logits(logits)
