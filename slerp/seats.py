"""Flat seats: marked regions on the tray top (a coaster, a printed square) found by colour.

A seat has no cavity; it differs from the tray top by colour. Seeded by a region known to lie on
the seat (the placed object's footprint, or a slot carried from the other view), the seat colour is
the median CIE Lab colour of the tray-top pixels under the seed (after a grey-world white balance);
every tray-top region of that colour is a seat, as its convex hull.
"""
from __future__ import annotations

import cv2
import numpy as np

from slerp.tabletop import Tabletop, convex_hull_mask, tray_outline, tray_top_height


def tray_top_mask(table: Tabletop, tolerance_m: float) -> np.ndarray:
    """bool (H, W): the tray's top surface (within ``tolerance_m`` of its top height, inside its outline); without
    a tray, the bare table (seats lying on it)."""
    if table.tray is None:
        standing = np.zeros(table.height.shape, bool)
        for region in table.regions:
            standing |= region.mask
        return (np.abs(table.height) < tolerance_m) & ~standing
    return tray_outline(table) & (np.abs(table.height - tray_top_height(table)) < tolerance_m)


def seat_colour(balanced: np.ndarray, table: Tabletop, seed: np.ndarray, colour_tolerance: float = 20.0,
                height_tolerance_m: float = 0.005) -> np.ndarray | None:
    """The median Lab colour of the surface under ``seed``; None when it looks like the rest of the surface."""
    top = tray_top_mask(table, height_tolerance_m)
    under = top & seed
    if under.sum() < 5 or top.sum() < 20:
        return None
    lab = cv2.cvtColor(balanced, cv2.COLOR_RGB2LAB).astype(np.float32)
    colour = np.median(lab[under], axis=0)
    surface = np.median(lab[top & ~seed], axis=0) if (top & ~seed).any() else colour
    return None if np.linalg.norm(colour - surface) < colour_tolerance else colour


def seat_regions(balanced: np.ndarray, table: Tabletop, seed: np.ndarray | None, colour_tolerance: float = 20.0,
                 height_tolerance_m: float = 0.005, min_px: int = 30, colour: np.ndarray | None = None) -> list[np.ndarray]:
    """Every surface region of the seed's colour (or of ``colour``, Lab), as convex hulls (empty when the
    seed looks like the bare surface)."""
    if colour is None:
        colour = None if seed is None else seat_colour(balanced, table, seed, colour_tolerance, height_tolerance_m)
    if colour is None:
        return []
    top = tray_top_mask(table, height_tolerance_m)
    lab = cv2.cvtColor(balanced, cv2.COLOR_RGB2LAB).astype(np.float32)
    close = top & (np.linalg.norm(lab - colour, axis=2) < colour_tolerance)
    close = cv2.morphologyEx(close.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    close = cv2.morphologyEx(close, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))  # an object standing on a seat splits it
    count, labels, stats, _ = cv2.connectedComponentsWithStats(close, connectivity=4)
    return [convex_hull_mask(labels == k) for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= min_px]


def best_overlap(regions: list[np.ndarray], seed: np.ndarray) -> int | None:
    """Index of the region sharing the most pixels with ``seed`` (None when none does)."""
    overlaps = [int((r & seed).sum()) for r in regions]
    return int(np.argmax(overlaps)) if overlaps and max(overlaps) > 0 else None
