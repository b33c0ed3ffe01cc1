"""``slots.backend=ncc``: the demonstrated slot's robot-view patch as a template, normalised
cross-correlation over the robot image, greedy non-maximum suppression. Each peak above
``slots.threshold`` is a similar slot: the demonstrated slot's mask moved to the peak."""
from __future__ import annotations

from typing import Any, ClassVar

import cv2
import numpy as np

from slerp.types import SlotCandidate, mask_box
from slotnet.imageio import to_gray


def shift_mask(mask: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """bool (H, W) moved by (dx, dy) px (what leaves the image is dropped)."""
    out = np.zeros_like(mask)
    h, w = mask.shape
    ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
    xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
    out[yd, xd] = mask[ys, xs]
    return out


def nms_peaks(score_map: np.ndarray, threshold: float, radius: float, max_peaks: int) -> list[tuple[int, int, float]]:
    """Greedy NMS: (x, y, score) of the highest peaks >= threshold, each at least ``radius`` px from the others."""
    work = score_map.copy()
    peaks: list[tuple[int, int, float]] = []
    r = max(1, int(round(radius)))
    while len(peaks) < max_peaks:
        _, best, _, (x, y) = cv2.minMaxLoc(work)
        if best < threshold:
            break
        peaks.append((int(x), int(y), float(best)))
        cv2.circle(work, (int(x), int(y)), r, -np.inf, thickness=-1)
    return peaks


def candidates_from_peaks(peaks: list[tuple[int, int, float]], template_origin: tuple[int, int], slot_mask: np.ndarray,
                          object_mask: np.ndarray, max_object_overlap: float, min_distance: float, limit: int) -> list[SlotCandidate]:
    """Peaks (template top-left corners) -> slot candidates, without the demonstrated slot and the object."""
    out: list[SlotCandidate] = []
    ox, oy = template_origin
    area = max(int(slot_mask.sum()), 1)
    for x, y, score in peaks:
        dx, dy = x - ox, y - oy
        if np.hypot(dx, dy) < min_distance:
            continue  # the demonstrated slot itself
        moved = shift_mask(slot_mask, dx, dy)
        if moved.sum() < 0.8 * area:
            continue  # mostly outside the image
        if (moved & object_mask).sum() > max_object_overlap * area:
            continue
        out.append(SlotCandidate(moved, score))
        if len(out) >= limit:
            break
    return out


class NccSlots:
    name: ClassVar[str] = "ncc"
    priority: ClassVar[int] = 10
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "normalised cross-correlation + NMS (no weights)"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg.slots

    def find(self, robot_image: np.ndarray, slot_mask: np.ndarray, object_mask: np.ndarray) -> list[SlotCandidate]:
        box = mask_box(slot_mask, 0.1)
        if box is None:
            return []
        x0, y0, x1, y1 = box
        gray = to_gray(robot_image)
        template = gray[y0:y1, x0:x1]
        if template.shape[0] < 4 or template.shape[1] < 4 or template.std() < 1e-3:
            return []
        score_map = cv2.matchTemplate(gray, template, cv2.TM_CCOEFF_NORMED)
        side = min(template.shape)
        peaks = nms_peaks(score_map, float(self.cfg.threshold), float(self.cfg.nms) * side, int(self.cfg.max_slots) + 8)
        return candidates_from_peaks(peaks, (x0, y0), slot_mask, object_mask, float(self.cfg.max_object_overlap),
                                     float(self.cfg.nms) * side, int(self.cfg.max_slots))


BACKEND = NccSlots
