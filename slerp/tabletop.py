"""The tabletop in one RGB-D view: the table plane, what stands on it, the tray and its cavities.

Every view is lifted with its depth and intrinsics. The table is the plane found by RANSAC that
has the most points near it and few points below it (the tray top is a plane too, but the table
around it lies below it). Heights are metres above that plane (positive towards the camera).
Objects are the connected regions more than ``object_height_m`` above the table, cut where the
depth jumps; the tray is the one with the largest footprint on the plane; its cavities are the
regions inside its outline lower than its top surface.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from slerp.geometry import Intrinsics

DEPTH_JUMP_M = 0.008  # a neighbour whose depth differs by more than this (and DEPTH_JUMP_SHARE of the depth) is another surface
DEPTH_JUMP_SHARE = 0.012


@dataclass
class Plane:
    """``normal · p + offset`` is the height of p above the plane (the camera side is positive)."""

    normal: np.ndarray
    offset: float

    def height(self, points: np.ndarray) -> np.ndarray:
        return points @ self.normal + self.offset

    def drop(self, points: np.ndarray, to_height_m: float = 0.0) -> np.ndarray:
        """``points`` (N, 3) moved along the normal to ``to_height_m`` above the plane: where they stand on it."""
        return points - (self.height(points) - to_height_m)[:, None] * self.normal[None, :]


@dataclass
class Region:
    """A connected region standing on the table: its pixels and the descriptors re-identification compares."""

    mask: np.ndarray
    height_m: float  # 95th percentile of its heights
    footprint_m2: float  # area of the convex hull of its points projected onto the table plane


@dataclass
class Tabletop:
    depth: np.ndarray  # float32 (H, W) metres, holes filled from the nearest valid pixel
    valid: np.ndarray  # bool (H, W): the sensor gave a depth there
    points: np.ndarray  # float32 (H, W, 3) camera frame
    plane: Plane
    height: np.ndarray  # float32 (H, W) metres above the table
    regions: list[Region]  # largest footprint first
    intrinsics: Intrinsics
    outline: np.ndarray  # bool (H, W): the filled convex hull of the tray (the largest region)
    top_m: float  # the tray's top height above the table
    top_spread_m: float  # the noise of the tray top's heights (robust standard deviation)

    has_tray: bool = True  # False: no wide flat region (flat seats directly on the table, or no tray in view)

    @property
    def tray(self) -> Region | None:
        return self.regions[0] if self.regions and self.has_tray else None

    @property
    def objects(self) -> list[Region]:
        """Every region but the tray."""
        return self.regions[1:] if self.tray is not None else list(self.regions)

    def without_tray(self) -> Tabletop:
        """The same view with its tray taken for one more region standing on the table (seats lying on the table)."""
        return replace(self, outline=np.zeros(self.depth.shape, bool), top_m=0.0, top_spread_m=0.0, has_tray=False)

    def plane_coordinates(self, mask: np.ndarray) -> np.ndarray:
        """(N, 2) metres: the mask's points in an orthonormal basis of the table plane."""
        basis = plane_basis(self.plane.normal)
        return self.points[mask].astype(np.float64) @ basis.T


def fill_nearest(depth: np.ndarray) -> np.ndarray:
    """Every 0 (no depth) replaced by the value of its nearest valid pixel."""
    holes = depth <= 0
    if not holes.any() or holes.all():
        return depth.copy()
    _, labels = cv2.distanceTransformWithLabels(holes.astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
    valid_labels = labels[~holes]
    lookup = np.zeros(int(labels.max()) + 1, np.float32)
    lookup[valid_labels] = depth[~holes]
    return lookup[labels].astype(np.float32)


def smooth_depth(depth: np.ndarray, size: int = 5) -> np.ndarray:
    """Holes filled from the nearest valid pixel, then a ``size`` x ``size`` median (sensor noise and speckle)."""
    filled = fill_nearest(depth.astype(np.float32))
    return cv2.medianBlur(filled, size)


def lift_depth(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """float32 (H, W, 3) camera-frame points of every pixel."""
    h, w = depth.shape
    cols = (np.arange(w, dtype=np.float32) - intrinsics.cx) / intrinsics.fx
    rows = (np.arange(h, dtype=np.float32) - intrinsics.cy) / intrinsics.fy
    points = np.empty((h, w, 3), np.float32)
    points[..., 0] = cols[None, :] * depth
    points[..., 1] = rows[:, None] * depth
    points[..., 2] = depth
    return points


def plane_from_points(points: np.ndarray) -> Plane:
    """Least-squares plane: the eigenvector of the smallest eigenvalue of the 3x3 covariance."""
    centre = points.mean(axis=0)
    centred = points - centre
    _, vectors = np.linalg.eigh(centred.T @ centred)
    normal = vectors[:, 0]
    offset = -float(normal @ centre)
    if offset < 0:  # the camera (origin) on the positive side
        normal, offset = -normal, -offset
    return Plane(normal, offset)


def fit_table_plane(points: np.ndarray, seed: int, iterations: int = 200, threshold_m: float = 0.006,
                    below_m: float = 0.02, below_weight: float = 3.0) -> Plane | None:
    """RANSAC over (N, 3) points: score = near points - ``below_weight`` x points more than ``below_m`` below."""
    if len(points) < 50:
        return None
    rng = np.random.default_rng(seed)
    best_score, best = -np.inf, None
    scale = 1.0 + points[:, 2] / 1.5  # sensor noise grows with distance
    picks = rng.integers(0, len(points), size=(iterations, 3))
    for i, j, k in picks:
        a, b, c = points[i], points[j], points[k]
        u, v = b - a, c - a
        normal = np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]])
        norm = float(np.sqrt(normal @ normal))
        if norm < 1e-9:
            continue
        normal = normal / norm
        offset = -float(normal @ a)
        if offset < 0:
            normal, offset = -normal, -offset
        heights = points @ normal + offset
        score = int((np.abs(heights) < threshold_m * scale).sum()) - below_weight * int((heights < -below_m).sum())
        if score > best_score:
            best_score, best = score, Plane(normal, offset)
    if best is None:
        return None
    for _ in range(2):  # refit on the inliers
        near = np.abs(best.height(points)) < threshold_m * scale
        if near.sum() < 10:
            break
        best = plane_from_points(points[near])
    return best


def plane_basis(normal: np.ndarray) -> np.ndarray:
    """(2, 3): two orthonormal vectors spanning the plane with ``normal``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.cross(normal, helper)
    first /= np.linalg.norm(first)
    return np.stack([first, np.cross(normal, first)])


def depth_edges(depth: np.ndarray) -> np.ndarray:
    """bool (H, W): pixels whose right or lower neighbour lies on another surface (a depth jump)."""
    edges = np.zeros(depth.shape, bool)
    jump_x = np.abs(np.diff(depth, axis=1)) > np.maximum(DEPTH_JUMP_M, DEPTH_JUMP_SHARE * depth[:, 1:])
    jump_y = np.abs(np.diff(depth, axis=0)) > np.maximum(DEPTH_JUMP_M, DEPTH_JUMP_SHARE * depth[1:, :])
    edges[:, :-1] |= jump_x
    edges[:-1, :] |= jump_y
    return edges


def footprint_area(coords: np.ndarray) -> float:
    """m²: the area of the convex hull of (N, 2) plane coordinates."""
    if len(coords) < 3:
        return 0.0
    hull = cv2.convexHull(coords.astype(np.float32))
    return float(cv2.contourArea(hull))


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """bool (H, W): every outer contour of ``mask`` filled."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros(mask.shape, np.uint8)
    cv2.drawContours(filled, contours, -1, 1, thickness=-1)
    return filled > 0


def convex_hull_mask(mask: np.ndarray) -> np.ndarray:
    """bool (H, W): the convex hull of ``mask``'s pixels."""
    ys, xs = np.nonzero(mask)
    out = np.zeros(mask.shape, np.uint8)
    if len(xs) >= 3:
        hull = cv2.convexHull(np.stack([xs, ys], axis=1).astype(np.int32))
        cv2.fillConvexPoly(out, hull, 1)
    return (out > 0) | mask


OUTLINE_ABOVE_TOP_M = 0.01  # the tray's outline: its region's pixels up to this above its top (what stands on it is not)
OUTLINE_KEPT_SHARE = 0.5  # ... when they are at least this share of the region (else the region's hull: no top to trust)
MEASURED_SHARE = 0.5  # a region stands on the table where at least this share of its pixels had a depth
TRAY_MIN_FOOTPRINT_M2 = 0.006  # a tray covers at least about 8 x 8 cm
BOARD_WIDER = 1.3  # a board footprint this many times the tray-like region's replaces it as the tray: two boxes side by
# side (12 cm high, 0.039 m²) are wide and flat enough to pass for a tray beside a seat plate of 0.053 m²
TRAY_FLATNESS = 1.5  # and is this many times wider (sqrt of its footprint) than high
BOARD_HEIGHT_M = 0.003  # a thin board (flat seats on a plate) stands at least this far above the table (4 mm splits a
# 4-5 mm board at 1 m, where the sensor noise is 2 mm)


def raised_regions(height: np.ndarray, points: np.ndarray, edges: np.ndarray, basis: np.ndarray, threshold_m: float,
                   min_px: int, valid: np.ndarray | None = None) -> list[Region]:
    """Connected regions more than ``threshold_m`` above the table, cut at depth edges, largest footprint first;
    without those of which under MEASURED_SHARE of the pixels had a depth (``valid``: the sensor's own pixels): the
    smoothing fills holes from their neighbours, and a wide hole (the sky beyond a table's far edge) filled so becomes
    a flat region above the table that passes for a tray."""
    above = (height > threshold_m) & ~edges
    count, labels, stats, _ = cv2.connectedComponentsWithStats(above.astype(np.uint8), connectivity=4)
    regions: list[Region] = []
    for label in range(1, count):
        if stats[label, cv2.CC_STAT_AREA] < min_px:
            continue
        x, y, w, h = stats[label, :4]
        mask = np.zeros(height.shape, bool)
        mask[y:y + h, x:x + w] = labels[y:y + h, x:x + w] == label
        if valid is not None and float(valid[mask].mean()) < MEASURED_SHARE:
            continue
        footprint = footprint_area(points[mask] @ basis.T)
        regions.append(Region(mask, float(np.percentile(height[mask], 95)), footprint))
    return sorted(regions, key=lambda r: -r.footprint_m2)


def is_tray(region: Region) -> bool:
    return region.footprint_m2 >= TRAY_MIN_FOOTPRINT_M2 and np.sqrt(region.footprint_m2) >= TRAY_FLATNESS * region.height_m


def build_tabletop(depth_m: np.ndarray, intrinsics: Intrinsics, seed: int, object_height_m: float = 0.01,
                   min_region_px: int = 40, plane_samples: int = 5000) -> Tabletop | None:
    """The tabletop of one view (None when no table plane can be fitted); the plane is fitted on about
    ``plane_samples`` pixels on a regular grid. ``regions[0]`` is the tray: the largest region when it is
    wide and flat, else a thin board found at ``BOARD_HEIGHT_M``."""
    valid = depth_m > 0
    depth = smooth_depth(depth_m, 3)  # 3x3 keeps a tray's thin walls
    points = lift_depth(depth, intrinsics)
    step = max(1, int(round(np.sqrt(depth.size / plane_samples))))
    sample = points[::step, ::step][valid[::step, ::step]].astype(np.float64)
    plane = fit_table_plane(sample, seed)
    if plane is None:
        return None
    height = (points @ plane.normal.astype(np.float32) + np.float32(plane.offset)).astype(np.float32)
    edges = depth_edges(depth)
    basis = plane_basis(plane.normal).astype(np.float32)
    regions = raised_regions(height, points, edges, basis, object_height_m, min_region_px, valid)
    boards = [r for r in raised_regions(height, points, edges, basis, BOARD_HEIGHT_M, min_region_px, valid) if is_tray(r)]
    # a board under flat seats is lower than any object: a tray-like region above object height whose footprint
    # is far smaller than the board's is a sliver (a distractor's rim, a fragment), not the tray
    if boards and (not regions or not is_tray(regions[0]) or boards[0].footprint_m2 > BOARD_WIDER * regions[0].footprint_m2):
        regions.insert(0, boards[0])
    has_tray = bool(regions) and is_tray(regions[0])
    if not has_tray:
        return Tabletop(depth, valid, points, plane, height, regions, intrinsics, np.zeros(depth.shape, bool), 0.0, 0.0, False)
    outline = convex_hull_mask(regions[0].mask)
    top, spread = top_height(height, regions, outline)
    # boxes standing on the tray's edge are part of its region, and their tops, seen in perspective, stick out past
    # its outline: the outline is the hull of the region's pixels no higher than its top (plus a box's least height)
    own = regions[0].mask & (height < top + OUTLINE_ABOVE_TOP_M)
    if own.sum() >= OUTLINE_KEPT_SHARE * regions[0].mask.sum():
        outline = convex_hull_mask(own)
        top, spread = top_height(height, regions, outline)
    return Tabletop(depth, valid, points, plane, height, regions, intrinsics, outline, top, spread)


def top_height(height: np.ndarray, regions: list[Region], outline: np.ndarray) -> tuple[float, float]:
    """(top, spread) in metres: the tray's top is the median of its heights near their 75th percentile in a
    ring just inside its outline (the border around the slots: boxes standing in the slots and thin walls
    between them do not move it); the spread is their robust standard deviation (sensor noise)."""
    if not regions:
        return 0.0, 0.0
    ring = outline & ~(cv2.erode(outline.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0) & regions[0].mask
    heights = height[ring] if ring.sum() >= 20 else height[regions[0].mask]
    upper = float(np.percentile(heights, 75))
    near = heights[np.abs(heights - upper) < 0.005]
    top = float(np.median(near))
    return top, float(1.4826 * np.median(np.abs(near - top)))


def tray_outline(tabletop: Tabletop) -> np.ndarray:
    """bool (H, W): the filled convex hull of the tray region (empty when there is none)."""
    return tabletop.outline


def tray_top_height(tabletop: Tabletop) -> float:
    """Metres: the height of the tray's top surface (:func:`top_height`)."""
    return tabletop.top_m


def cavities(tabletop: Tabletop, gap_m: float, min_px: int, border_px: int = 2, expected_m2: float = 0.0) -> list[np.ndarray]:
    """The tray's cavities: regions inside its outline lower than its top by more than ``gap_m`` (or 2.5 x
    the top's noise),
    not touching the outline's border (those are the tray's outer side faces); each its convex hull. A region
    far larger than the typical one, or (given ``expected_m2``, a cavity's footprint known from another view)
    than the expected footprint on the table plane, is split where it narrows (walls that lost their depth)."""
    outline = tray_outline(tabletop)
    if not outline.any():
        return []
    top = tray_top_height(tabletop)
    low = outline & (tabletop.height < top - max(gap_m, 2.5 * tabletop.top_spread_m))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(low.astype(np.uint8), connectivity=4)
    inner = cv2.erode(outline.astype(np.uint8), np.ones((2 * border_px + 1, 2 * border_px + 1), np.uint8)) > 0
    components = []
    for label in range(1, count):
        if stats[label, cv2.CC_STAT_AREA] < min_px:
            continue
        component = labels == label
        if (component & ~inner).sum() > 0.05 * stats[label, cv2.CC_STAT_AREA]:
            continue
        components.append(component)
    areas = [float(c.sum()) for c in components]
    typical = float(np.median([a for a in areas if a >= 0.25 * max(areas)])) if areas else 0.0  # slivers aside
    out = []
    for component in components:  # one far larger than the typical cavity may be several joined
        merged = component.sum() > MERGED_CAVITY_RATIO * typical or (
            expected_m2 > 0 and footprint_area(tabletop.plane_coordinates(component & tabletop.valid)) > MERGED_CAVITY_RATIO * expected_m2)
        parts = split_at_bridges(component, min_px) if merged else [component]
        out.extend(convex_hull_mask(part) for part in parts)
    return out


MERGED_CAVITY_RATIO = 1.5


def split_at_bridges(component: np.ndarray, min_px: int) -> list[np.ndarray]:
    """A region that an opening of up to 7 px cuts into parts of at least ``min_px`` (two cavities joined where
    the thin wall between them lost its depth) as those parts, each grown back into the region; else itself."""
    for side in (5, 7):
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (side, side))
        count, labels, stats, _ = cv2.connectedComponentsWithStats(cv2.erode(component.astype(np.uint8), kernel), connectivity=4)
        keep = [k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= min_px]
        if len(keep) < 2:
            continue
        grown = np.where(np.isin(labels, keep), labels, 0).astype(np.int32)
        for _ in range(side):  # each part grows into the region's unclaimed pixels, one pixel a step
            spread = cv2.dilate(grown.astype(np.float32), np.ones((3, 3), np.uint8)).astype(np.int32)
            grown = np.where((grown == 0) & component, spread, grown)
        return [grown == k for k in keep]
    return [component]
