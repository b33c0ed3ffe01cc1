"""Data passed between the SLeRP stages.

Images are RGB uint8 (H, W, 3), masks bool (H, W), pixels float (N, 2) as (u, v), boxes
(x0, y0, x1, y1) ints with x1/y1 exclusive.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

Box = tuple[int, int, int, int]


@dataclass
class Matches:
    """2-D correspondences between image A and image B: ``points_a[k]`` <-> ``points_b[k]`` (N, 2), full-image px."""

    points_a: np.ndarray
    points_b: np.ndarray
    scores: np.ndarray

    def __len__(self) -> int:
        return len(self.points_a)

    @staticmethod
    def empty() -> "Matches":
        return Matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))

    def subset(self, keep: np.ndarray) -> "Matches":
        return Matches(self.points_a[keep], self.points_b[keep], self.scores[keep])


@dataclass
class Reidentification:
    """The object and the demonstrated slot found in the robot view (empty masks when not found)."""

    object_mask: np.ndarray
    slot_mask: np.ndarray
    object_score: float
    slot_score: float
    notes: list[str] = field(default_factory=list)
    similar: list["SlotCandidate"] | None = None  # depth-checked similar empty slots, when the backend finds them
    tray_transform: np.ndarray | None = None  # (4, 4) human camera -> robot camera for the tray, when registered
    # every turn of that tray registration as it was scored: (the bonus of the boxes standing in the tray,
    # slerp.registration.TurnScore), for result.json's tray report
    tray_turns: list[tuple[float, Any]] | None = None


@dataclass
class SlotCandidate:
    """A similar empty slot in the robot view."""

    mask: np.ndarray
    score: float


def mask_box(mask: np.ndarray, pad: float, shape: tuple[int, int] | None = None, min_pad_px: int = 4) -> Box | None:
    """Bounding box of ``mask`` grown by ``pad`` x its longer side (and ``min_pad_px``) on each side, clipped; None if empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None
    h, w = mask.shape if shape is None else shape
    y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    grow = int(round(pad * max(y1 - y0, x1 - x0))) + min_pad_px
    return max(0, x0 - grow), max(0, y0 - grow), min(w, x1 + grow), min(h, y1 + grow)


def within_distance(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """bool (H, W): pixels within ``radius_px`` (Euclidean) of ``mask``.

    The same set as ``slotnet.imageio.dilate_mask`` with a disc, but through the distance transform,
    whose cost does not grow with the radius: context discs here are hundreds of pixels wide, where
    a kernel dilation takes seconds.
    """
    from slotnet.imageio import exact_distance

    if not mask.any():
        return np.zeros_like(mask, dtype=bool)
    if radius_px <= 0:
        return mask.astype(bool).copy()
    distance = exact_distance((~mask.astype(bool)).astype(np.uint8))  # the same bits whatever the process did before
    return distance <= radius_px
