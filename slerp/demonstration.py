"""The human demonstration: slot, object and end-object masks on human_start / human_end.

* slot mask on human_start: Slot-Net (``--checkpoint``) or given;
* object mask on human_start (video-style demos, the object is visible at the start): the largest
  blob of the image difference OUTSIDE the (dilated) predicted slot;
* end-object mask on human_end: the largest blob of the difference ON AND AROUND the slot
  (the slot dilated by ``demo.slot_margin`` x slot size).
Each of the three can be given instead.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from slerp.types import within_distance
from slotnet.imageio import gray_difference


@dataclass
class Demonstration:
    slot_mask: np.ndarray
    object_mask: np.ndarray
    end_object_mask: np.ndarray
    sources: dict[str, str]  # "slot_mask" -> "given" | "slotnet" ; object masks -> "given" | "difference"
    slot_score: float | None = None


def changed_pixels(start: np.ndarray, end: np.ndarray, threshold: int, close_px: int = 0) -> np.ndarray:
    """bool (H, W): |gray(start) - gray(end)| > threshold, opened with a 3x3 kernel (noise, JPEG ringing),
    then closed with a disc of radius ``close_px`` (an object whose colour is close to what it covers
    leaves a difference in pieces)."""
    changed = (gray_difference(start, end) > threshold).astype(np.uint8)
    changed = cv2.morphologyEx(changed, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    if close_px > 0:
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * close_px + 1, 2 * close_px + 1))
        changed = cv2.morphologyEx(changed, cv2.MORPH_CLOSE, disc)
    return changed > 0


def largest_blob(mask: np.ndarray, min_px: int) -> np.ndarray:
    """The largest 8-connected component of ``mask`` with its holes filled; empty when under ``min_px``."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if count <= 1:
        return np.zeros_like(mask, dtype=bool)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[best, cv2.CC_STAT_AREA] < min_px:
        return np.zeros_like(mask, dtype=bool)
    blob = (labels == best).astype(np.uint8)
    contours, _ = cv2.findContours(blob, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(blob)
    cv2.drawContours(filled, contours, -1, 1, thickness=-1)
    return filled > 0


def around_slot(slot_mask: np.ndarray, margin: float) -> np.ndarray:
    size = float(np.sqrt(max(int(slot_mask.sum()), 1)))
    return within_distance(slot_mask, margin * size)


def object_from_difference(changed: np.ndarray, slot_mask: np.ndarray, cfg: Any) -> np.ndarray:
    """The object on human_start: the largest changed blob outside the slot and its surroundings."""
    return largest_blob(changed & ~around_slot(slot_mask, float(cfg.demo.slot_margin)), int(cfg.demo.min_object_px))


def end_object_from_difference(changed: np.ndarray, slot_mask: np.ndarray, cfg: Any) -> np.ndarray:
    """The object on human_end: the largest changed blob on and around the slot."""
    return largest_blob(changed & around_slot(slot_mask, float(cfg.demo.slot_margin)), int(cfg.demo.min_object_px))


def build_demonstration(start: np.ndarray, end: np.ndarray, cfg: Any, slot_mask: np.ndarray | None,
                        object_mask: np.ndarray | None, end_object_mask: np.ndarray | None, slotnet_model: Any = None) -> Demonstration:
    """Fill in the masks that were not given (see the module docstring)."""
    sources: dict[str, str] = {}
    slot_score = None
    if slot_mask is None:
        from slerp.slot_model import predict_slot

        slot_mask, slot_score = predict_slot(slotnet_model, start, end)
        sources["slot_mask"] = "slotnet"
    else:
        sources["slot_mask"] = "given"
    changed = None
    if object_mask is None or end_object_mask is None:
        close_px = int(round(float(cfg.demo.close_fraction) * max(start.shape[:2])))
        changed = changed_pixels(start, end, int(cfg.demo.diff_threshold), close_px)
    if object_mask is None:
        object_mask = object_from_difference(changed, slot_mask, cfg)
        sources["object_mask"] = "difference"
    else:
        sources["object_mask"] = "given"
    if end_object_mask is None:
        end_object_mask = end_object_from_difference(changed, slot_mask, cfg)
        sources["end_object_mask"] = "difference"
    else:
        sources["end_object_mask"] = "given"
    return Demonstration(slot_mask, object_mask, end_object_mask, sources, slot_score)
