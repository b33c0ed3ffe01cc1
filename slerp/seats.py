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

from slerp.tabletop import Tabletop, convex_hull_mask, plane_basis, tray_outline, tray_top_height
from slerp.types import within_distance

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


def seat_surface(table: Tabletop, height_m: float, tolerance_m: float = 0.005) -> np.ndarray:
    """bool (H, W): the pixels within ``tolerance_m`` of ``height_m`` above the table, off every object standing on it
    (the seats' surface, whether they lie on a board or on the table, wherever the tray was found or not; a seat
    itself may be found as a flat region standing on the table)."""
    standing = np.zeros(table.height.shape, bool)
    for region in table.objects:
        if region.height_m > height_m + tolerance_m:
            standing |= region.mask
    return table.valid & (np.abs(table.height - height_m) < tolerance_m) & ~standing


def seed_core(seed: np.ndarray) -> np.ndarray:
    """``seed`` eroded by ``CORE_SHARE`` of its side (the seed itself when that leaves under 5 pixels)."""
    radius = int(CORE_SHARE * np.sqrt(float(seed.sum())))
    if radius < 1:
        return seed
    core = cv2.erode(seed.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))) > 0
    return core if core.sum() >= 5 else seed


def seat_colour(lab: np.ndarray, top: np.ndarray, seed: np.ndarray, colour_tolerance: float = 20.0,
                ring: bool = False) -> np.ndarray | None:
    """The median Lab colour of the surface ``top`` under the seed's core; None when it looks like the rest of the
    surface (with ``ring``, a seed covering a whole seat: like the surface in a ring just around it, since the
    other seats may cover most of the top)."""
    under = top & seed_core(seed)
    if under.sum() < 5 or top.sum() < 20:
        return None
    colour = np.median(lab[under], axis=0)
    rest = top & ~seed
    if ring:
        width = max(2, int(CORE_SHARE * np.sqrt(float(seed.sum()))))
        rest &= within_distance(seed, 2 + width) & ~within_distance(seed, 2)
    surface = np.median(lab[rest], axis=0) if rest.sum() >= 5 else colour
    return None if np.linalg.norm(colour - surface) < colour_tolerance else colour


def seat_regions(lab: np.ndarray, table: Tabletop, seed: np.ndarray | None, colour_tolerance: float = 20.0,
                 height_tolerance_m: float = 0.005, min_px: int = 30, colour: np.ndarray | None = None,
                 top: np.ndarray | None = None) -> list[np.ndarray]:
    """Every surface region of the seed's colour (or of ``colour``, Lab), as convex hulls (empty when the
    seed looks like the bare surface); ``lab`` is the view's :func:`lab_image`; ``top`` the surface (default:
    :func:`tray_top_mask`)."""
    top = tray_top_mask(table, height_tolerance_m) if top is None else top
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


def pad_centres(table: Tabletop, pads: list[np.ndarray]) -> np.ndarray:
    """(K, 2) metres: each pad's centre in the table plane's basis (:meth:`Tabletop.plane_coordinates`)."""
    return np.array([table.plane_coordinates(p & table.valid).mean(axis=0) if (p & table.valid).any()
                     else np.full(2, np.nan) for p in pads]).reshape(-1, 2)


def rigid_2d(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares 2-D rotation (2, 2) and translation (2,) with ``target ≈ R · source + t`` (N >= 2)."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    a, b = source - mu_s, target - mu_t
    angle = np.arctan2(float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()), float((a * b).sum()))
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return rotation, mu_t - rotation @ mu_s


def pad_layout_fits(source: np.ndarray, target: np.ndarray, tolerance_m: float) -> list[tuple[int, float, np.ndarray, np.ndarray]]:
    """The 2-D rigid fits carrying the pad centres ``source`` (N, 2) onto ``target`` (M, 2) that match the most
    pads, each as (matched pads, rms metres, R, t), distinct, fewest residual first. Every pair of source pads
    against every pair of target pads as far apart gives a hypothesis; a source pad is matched when carried within
    ``tolerance_m`` of a target pad; each is refined by least squares over its matches."""
    n, m = len(source), len(target)
    if n < 2 or m < 2:
        return []
    first_s, second_s = np.triu_indices(n, 1)
    first_t, second_t = np.nonzero(~np.eye(m, dtype=bool))
    gap_s = np.linalg.norm(source[second_s] - source[first_s], axis=1)
    gap_t = np.linalg.norm(target[second_t] - target[first_t], axis=1)
    which_s, which_t = np.nonzero(np.abs(gap_s[:, None] - gap_t[None, :]) < tolerance_m)
    if not len(which_s):
        return []
    d_s = source[second_s[which_s]] - source[first_s[which_s]]
    d_t = target[second_t[which_t]] - target[first_t[which_t]]
    angle = np.arctan2(d_t[:, 1], d_t[:, 0]) - np.arctan2(d_s[:, 1], d_s[:, 0])
    cos, sin = np.cos(angle), np.sin(angle)
    rotations = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)  # (C, 2, 2)
    mid_s = 0.5 * (source[first_s[which_s]] + source[second_s[which_s]])
    mid_t = 0.5 * (target[first_t[which_t]] + target[second_t[which_t]])
    shifts = mid_t - np.einsum("cab,cb->ca", rotations, mid_s)
    carried = np.einsum("cab,nb->cna", rotations, source) + shifts[:, None]  # (C, N, 2)
    distance = np.linalg.norm(carried[:, :, None] - target[None, None], axis=3)  # (C, N, M)
    nearest, gaps = distance.argmin(axis=2), distance.min(axis=2)
    matched = (gaps < tolerance_m).sum(axis=1)
    best = int(matched.max())
    fits: list[tuple[int, float, np.ndarray, np.ndarray]] = []
    for c in np.nonzero(matched == best)[0]:
        keep = gaps[c] < tolerance_m
        rotation, shift = rigid_2d(source[keep], target[nearest[c][keep]])
        residual = np.linalg.norm(source[keep] @ rotation.T + shift - target[nearest[c][keep]], axis=1)
        if any(np.abs(f[3] - shift).max() < tolerance_m and np.abs(f[2] - rotation).max() < 0.1 for f in fits):
            continue
        fits.append((best, float(np.sqrt(np.mean(residual ** 2))), rotation, shift))
    return sorted(fits, key=lambda f: f[1])


def plane_frame(table: Tabletop) -> np.ndarray:
    """(4, 4) table plane -> camera: x, y along :func:`plane_basis`, z the normal, origin on the plane."""
    basis = plane_basis(table.plane.normal)
    frame = np.eye(4)
    frame[:3, :3] = np.stack([basis[0], basis[1], table.plane.normal], axis=1)
    frame[:3, 3] = -table.plane.offset * table.plane.normal
    return frame


def planar_transform(source: Tabletop, target: Tabletop, rotation: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """(4, 4) source camera -> target camera: a 2-D rigid motion (``rotation``, ``shift``) of the table plane's
    coordinates (:func:`pad_centres`), heights above the table kept."""
    motion = np.eye(4)
    motion[:2, :2] = rotation
    motion[:2, 3] = shift
    return plane_frame(target) @ motion @ np.linalg.inv(plane_frame(source))
