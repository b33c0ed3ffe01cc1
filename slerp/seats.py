"""Flat seats: marked regions on the tray top (a coaster, a printed square) found by colour.

A seat has no cavity; it differs from the tray top by colour. Seeded by a region known to lie on
the seat (the placed object's footprint, or a slot carried from the other view), the seat colour is
the median CIE Lab colour of the tray-top pixels under the seed's core (after a grey-world white
balance); every tray-top region of that colour is a seat, as its convex hull. Each view's Lab image
is converted once (:func:`lab_image`) and handed to these functions.
"""
from __future__ import annotations

import cv2
import numpy as np

from slerp.tabletop import Tabletop, convex_hull_mask, tray_outline, tray_top_height

CORE_SHARE = 0.15  # the seed's core: eroded by this share of its side (its rim may lie off the seat)


def lab_image(balanced: np.ndarray) -> np.ndarray:
    """float32 (H, W, 3): CIE Lab of a white-balanced RGB uint8 image (OpenCV's 8-bit scaling)."""
    return cv2.cvtColor(balanced, cv2.COLOR_RGB2LAB).astype(np.float32)


def tray_top_mask(table: Tabletop, tolerance_m: float) -> np.ndarray:
    """bool (H, W): the tray's top surface (within ``tolerance_m`` of its top height, inside its outline); without
    a tray, the bare table (seats lying on it)."""
    if table.tray is None:
        standing = np.zeros(table.height.shape, bool)
        for region in table.regions:
            standing |= region.mask
        return (np.abs(table.height) < tolerance_m) & ~standing
    return tray_outline(table) & (np.abs(table.height - tray_top_height(table)) < tolerance_m)


def seed_core(seed: np.ndarray) -> np.ndarray:
    """``seed`` eroded by ``CORE_SHARE`` of its side (the seed itself when that leaves under 5 pixels)."""
    radius = int(CORE_SHARE * np.sqrt(float(seed.sum())))
    if radius < 1:
        return seed
    core = cv2.erode(seed.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))) > 0
    return core if core.sum() >= 5 else seed


def seat_colour(lab: np.ndarray, top: np.ndarray, seed: np.ndarray, colour_tolerance: float = 20.0) -> np.ndarray | None:
    """The median Lab colour of the surface ``top`` under the seed's core; None when it looks like the rest of the surface."""
    under = top & seed_core(seed)
    if under.sum() < 5 or top.sum() < 20:
        return None
    colour = np.median(lab[under], axis=0)
    surface = np.median(lab[top & ~seed], axis=0) if (top & ~seed).any() else colour
    return None if np.linalg.norm(colour - surface) < colour_tolerance else colour


def seat_regions(lab: np.ndarray, table: Tabletop, seed: np.ndarray | None, colour_tolerance: float = 20.0,
                 height_tolerance_m: float = 0.005, min_px: int = 30, colour: np.ndarray | None = None) -> list[np.ndarray]:
    """Every surface region of the seed's colour (or of ``colour``, Lab), as convex hulls (empty when the
    seed looks like the bare surface); ``lab`` is the view's :func:`lab_image`."""
    top = tray_top_mask(table, height_tolerance_m)
    if colour is None:
        colour = None if seed is None else seat_colour(lab, top, seed, colour_tolerance)
    if colour is None:
        return []
    close = top & (np.linalg.norm(lab - colour, axis=2) < colour_tolerance)
    close = cv2.morphologyEx(close.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    close = cv2.morphologyEx(close, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))  # an object standing on a seat splits it
    count, labels, stats, _ = cv2.connectedComponentsWithStats(close, connectivity=4)
    return [convex_hull_mask(labels == k) for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= min_px]


def best_overlap(regions: list[np.ndarray], seed: np.ndarray) -> int | None:
    """Index of the region sharing the most pixels with ``seed`` (None when none does)."""
    overlaps = [int((r & seed).sum()) for r in regions]
    return int(np.argmax(overlaps)) if overlaps and max(overlaps) > 0 else None
