"""The static scene between two RGB-D views: the camera motion matched on the bare table alone.

SIFT keypoints of the bare table (at STATIC_SCALE: the table's texture is coarse, and SIFT's cost goes with the
pixels) are matched across the views, lifted to 3-D and fitted rigidly by RANSAC (:func:`table_motion`). A table
whose texture repeats turned (checks, tiles, dots, stripes, a texture repeated mirrored both ways) gives no motion
(:func:`turned_self_similarity`): a match lands on a point's turned twin as readily as on the point, and from a
camera across the table more readily (such matches fit the motion turned by 180 degrees).

Where SIFT finds no motion (a camera moved 40-180 degrees around the table sees the texture foreshortened the other
way, and fine grain one camera resolves is a blur to the other), :func:`dense_table_motion` searches the turn directly:
both bare tables rectified onto their planes (seen from above, 1 cm cells), and for every turn of one in 5-degree
steps the masked normalised cross-correlation over all shifts at once (FFT), each scored by its NCC times the square
root of the overlap (a z-score: a small overlap correlates well by chance). The best turn counts only when every turn
45 or more degrees away scores well under it, which a table matched against another table, a texture of repeated
dots and a texture repeated turned all fail. (SIFT on the rectified tables found the motion in one more `view` scene of
16 on tuning seed 22500: fine features blur away in the far camera's rectified image.)
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from slerp.features import match_descriptors, sift_features
from slerp.geometry import make_transform, project_points, ransac_rigid
from slerp.tabletop import Tabletop, plane_basis
from slotnet.imageio import to_gray

TABLE_BAND_M = 0.004  # table pixels: this close to the plane, away from everything standing on it
STATIC_SCALE = 0.5
STATIC_FEATURES = 1000
STATIC_MIN_INLIERS = 10  # a plain table gives few matches; with the normal check below, 10 inliers within 6 mm were right to 0.5 deg
STATIC_ITERATIONS = 150
STATIC_INLIER_M = 0.006
STATIC_NORMAL_DEG = 6.0  # the static motion must carry one table normal onto the other within this
SELF_TWIN_APART_M = 0.02  # a feature's twin in its own view lies at least this far from it (not the same blob again)
DISTINCT_TURN_DEG = 45.0  # a self-similarity turned past this makes the motion's turn a guess
DENSE_CELL_M = 0.01  # the rectified table's cell: the turn needs the coarse texture only, and the FFTs go with the cells
DENSE_MAX_SIDE_M = 1.6  # the rectified table's extent at most: the FFTs' cost goes with it, and a tabletop camera sees less
DENSE_TURN_STEP_DEG = 5.0
DENSE_CONTRAST_M = 0.05  # the local mean and contrast removed over this scale (light and white balance change)
DENSE_MIN_OVERLAP_M2 = 0.05
DENSE_RIVAL_RATIO = 0.6  # tuning seeds: right turns scored their best rival at 0.26-0.69, tables of two kinds at 0.74+


def table_mask(tabletop: Tabletop) -> np.ndarray:
    """Pixels of the bare table: on the plane, away from every region standing on it (the tray included)."""
    standing = np.zeros(tabletop.depth.shape, bool)
    for region in tabletop.regions:
        standing |= region.mask
    standing |= tabletop.outline
    standing = cv2.dilate(standing.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0
    return tabletop.valid & (np.abs(tabletop.height) < TABLE_BAND_M) & ~standing


def table_features(image: np.ndarray, tabletop: Tabletop) -> tuple[np.ndarray, np.ndarray]:
    """SIFT on the bare table at STATIC_SCALE: (camera-frame points (N, 3), descriptors (N, 128)) of the keypoints
    with depth."""
    mask = cv2.resize(table_mask(tabletop).astype(np.uint8), None, fx=STATIC_SCALE, fy=STATIC_SCALE,
                      interpolation=cv2.INTER_NEAREST) > 0
    small = cv2.resize(image, (mask.shape[1], mask.shape[0]), interpolation=cv2.INTER_AREA)
    pixels, descriptors = sift_features(small, mask, STATIC_FEATURES)
    pixels = (pixels + 0.5) / STATIC_SCALE - 0.5
    cols = np.clip(np.rint(pixels[:, 0]).astype(np.int64), 0, image.shape[1] - 1)
    rows = np.clip(np.rint(pixels[:, 1]).astype(np.int64), 0, image.shape[0] - 1)
    valid = tabletop.valid[rows, cols]
    return tabletop.points[rows[valid], cols[valid]].astype(np.float64), descriptors[valid]


def turn_about_normal(transform: np.ndarray, normal: np.ndarray) -> float:
    """The rotation angle (degrees, in (-180, 180]) of ``transform`` about the unit ``normal``."""
    axis = plane_basis(normal)[0]
    turned = transform[:3, :3] @ axis
    return float(np.degrees(np.arctan2(np.cross(axis, turned) @ normal, axis @ turned)))


def turned_self_similarity(normal: np.ndarray, points: np.ndarray, descriptors: np.ndarray, seed: int = 0) -> float | None:
    """The turn (degrees about the table ``normal``) of a rigid motion carrying the table's texture onto itself, or
    None. Each feature's nearest other feature of the same view (ratio test against the next) is its twin; a turn
    past DISTINCT_TURN_DEG supported by STATIC_MIN_INLIERS twins means the texture repeats turned, so that a match
    across views can land on the turned twin as readily as on the point itself (from a camera across the table, the
    turned twin even looks more alike)."""
    if len(descriptors) < 3:
        return None
    pairs = []
    for candidates in cv2.BFMatcher(cv2.NORM_L2).knnMatch(descriptors, descriptors, k=3):
        others = [m for m in candidates if m.trainIdx != m.queryIdx]
        if len(others) >= 2 and others[0].distance < 0.8 * others[1].distance:
            pairs.append((others[0].queryIdx, others[0].trainIdx))
    if len(pairs) < STATIC_MIN_INLIERS:
        return None
    pair_array = np.array(pairs, np.int64)
    a, b = points[pair_array[:, 0]], points[pair_array[:, 1]]
    apart = np.linalg.norm(a - b, axis=1) > SELF_TWIN_APART_M  # not one blob's two detections
    fit = ransac_rigid(a[apart], b[apart], STATIC_INLIER_M, STATIC_MIN_INLIERS, STATIC_ITERATIONS, seed)
    if fit.transform is None:
        return None
    turn = turn_about_normal(fit.transform, normal)
    return turn if abs(turn) > DISTINCT_TURN_DEG else None


def normal_turn_deg(transform: np.ndarray, normal_a: np.ndarray, normal_b: np.ndarray) -> float:
    """Degrees between ``transform``'s image of ``normal_a`` and ``normal_b``."""
    return float(np.degrees(np.arccos(np.clip((transform[:3, :3] @ normal_a) @ normal_b, -1.0, 1.0))))


def table_motion(source: tuple[np.ndarray, Tabletop], target: tuple[np.ndarray, Tabletop], seed: int = 0) -> np.ndarray | None:
    """The camera motion ``p_target = S · p_source`` for points that stay put, from the bare table of each
    (image, tabletop) view: SIFT matches fitted rigidly, else :func:`dense_table_motion`. None when either texture
    repeats turned (:func:`turned_self_similarity`) or when neither finds the tables alike."""
    (points_a, desc_a), (points_b, desc_b) = table_features(*source), table_features(*target)
    normals = source[1].plane.normal, target[1].plane.normal
    for normal, points, descriptors in ((normals[0], points_a, desc_a), (normals[1], points_b, desc_b)):
        if turned_self_similarity(normal, points, descriptors, seed) is not None:
            return None
    pairs, _ = match_descriptors(desc_a, desc_b, 0.8, True)
    if len(pairs) >= STATIC_MIN_INLIERS:
        fit = ransac_rigid(points_a[pairs[:, 0]], points_b[pairs[:, 1]], STATIC_INLIER_M, STATIC_MIN_INLIERS, STATIC_ITERATIONS, seed)
        if fit.transform is not None and normal_turn_deg(fit.transform, *normals) < STATIC_NORMAL_DEG:
            return fit.transform
    return dense_table_motion(source, target)


@dataclass
class RectifiedTable:
    """A bare table seen from above: cells of DENSE_CELL_M on its plane (x, y along :func:`plane_basis`)."""

    texture: np.ndarray  # float32 (h, w): grey with its local mean and contrast removed, 0 off the bare table
    mask: np.ndarray  # float32 (h, w): 1 on the bare table
    plane_to_camera: np.ndarray  # 4x4: plane coordinates (x, y on the plane, z along the normal) -> camera frame
    corner_m: np.ndarray  # (2,): the plane coordinates of cell (0, 0)


def plane_frame(tabletop: Tabletop) -> np.ndarray:
    """4x4 plane coordinates -> camera frame: x, y along :func:`plane_basis`, z along the normal (right-handed in
    every view, so that two views' rectified tables differ by a turn and a shift, never a mirror)."""
    normal = tabletop.plane.normal
    return make_transform(np.column_stack([*plane_basis(normal), normal]), -tabletop.plane.offset * normal)


def rectified_table(image: np.ndarray, tabletop: Tabletop, cell_m: float = DENSE_CELL_M) -> RectifiedTable | None:
    """The bare table (:func:`table_mask`) resampled onto its plane, its grey normalised locally (DENSE_CONTRAST_M); the
    extent is that of the table pixels (0.5-99.5 percentiles), at most DENSE_MAX_SIDE_M a side. None without table."""
    mask = table_mask(tabletop)
    if mask.sum() < 100:
        return None
    frame = plane_frame(tabletop)
    coords = tabletop.plane_coordinates(mask)  # the frame's x, y: its origin lies along the normal
    low, high = np.percentile(coords, 0.5, axis=0), np.percentile(coords, 99.5, axis=0)
    half = np.minimum((high - low) / 2, DENSE_MAX_SIDE_M / 2)
    corner = (low + high) / 2 - half
    cols, rows = (np.maximum(np.ceil(2 * half / cell_m), 2)).astype(int)
    x, y = np.meshgrid(corner[0] + np.arange(cols) * cell_m, corner[1] + np.arange(rows) * cell_m)
    on_plane = frame[:3, 3] + x[..., None] * frame[:3, 0] + y[..., None] * frame[:3, 1]
    pixels, in_front = project_points(on_plane.reshape(-1, 3), tabletop.intrinsics)
    map_u = pixels[:, 0].reshape(rows, cols).astype(np.float32)
    map_v = pixels[:, 1].reshape(rows, cols).astype(np.float32)
    grey = cv2.GaussianBlur(to_gray(image).astype(np.float32), (0, 0), 1.0)
    grey = cv2.remap(grey, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    on_table = cv2.remap(mask.astype(np.uint8), map_u, map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)
    on_table = cv2.erode(on_table * in_front.reshape(rows, cols), np.ones((3, 3), np.uint8)).astype(np.float32)
    sigma = DENSE_CONTRAST_M / cell_m
    weight = cv2.GaussianBlur(on_table, (0, 0), sigma) + 1e-6
    detail = (grey - cv2.GaussianBlur(grey * on_table, (0, 0), sigma) / weight) * on_table
    contrast = np.sqrt(cv2.GaussianBlur(detail * detail, (0, 0), sigma) / weight + 1.0)
    return RectifiedTable((detail / contrast).astype(np.float32), on_table, frame, corner)


class MaskedCorrelation:
    """Masked normalised cross-correlation of a fixed image with moving ones at every shift (Padfield 2012, by FFT):
    only pixels inside both masks count, and each shift's NCC is taken over its own overlap."""

    def __init__(self, fixed: np.ndarray, fixed_mask: np.ndarray, moving_shape: tuple[int, int]) -> None:
        self.shape = (cv2.getOptimalDFTSize(fixed.shape[0] + moving_shape[0]),
                      cv2.getOptimalDFTSize(fixed.shape[1] + moving_shape[1]))
        self.fixed = [np.fft.rfft2(a, self.shape) for a in (fixed * fixed_mask, fixed * fixed * fixed_mask, fixed_mask)]

    def __call__(self, moving: np.ndarray, moving_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(NCC, overlap in pixels), both indexed by the shift (dy, dx) modulo the FFT shape: fixed(p + d) ~ moving(p)."""
        values, squares, mask = (np.conj(np.fft.rfft2(a, self.shape))
                                 for a in (moving * moving_mask, moving * moving * moving_mask, moving_mask))
        fixed_values, fixed_squares, fixed_mask = self.fixed

        def correlate(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return np.fft.irfft2(a * b, self.shape)

        overlap = np.maximum(np.rint(correlate(fixed_mask, mask)), 1.0)
        sum_fixed, sum_moving = correlate(fixed_values, mask), correlate(fixed_mask, values)
        covariance = correlate(fixed_values, values) - sum_fixed * sum_moving / overlap
        variance_fixed = correlate(fixed_squares, mask) - sum_fixed * sum_fixed / overlap
        variance_moving = correlate(fixed_mask, squares) - sum_moving * sum_moving / overlap
        ncc = covariance / np.sqrt(np.maximum(variance_fixed * variance_moving, 1e-6))
        return ncc, overlap


def dense_table_motion(source: tuple[np.ndarray, Tabletop], target: tuple[np.ndarray, Tabletop]) -> np.ndarray | None:
    """The camera motion ``p_target = S · p_source`` from the rectified bare tables (module docstring), or None when
    no turn stands out (every turn DISTINCT_TURN_DEG or more from the best must score under DENSE_RIVAL_RATIO of it).
    The turn is found to DENSE_TURN_STEP_DEG / 2 and the shift to a cell: what the tray's turn prior needs."""
    moving, fixed = rectified_table(*source), rectified_table(*target)
    if moving is None or fixed is None:
        return None
    # the source on a square canvas of its diagonal, so that no turn cuts its corners off
    side = int(np.ceil(np.hypot(*moving.texture.shape))) + 2
    pad_y, pad_x = (side - moving.texture.shape[0]) // 2, (side - moving.texture.shape[1]) // 2
    canvas = [cv2.copyMakeBorder(a, pad_y, side - a.shape[0] - pad_y, pad_x, side - a.shape[1] - pad_x, cv2.BORDER_CONSTANT)
              for a in (moving.texture, moving.mask)]
    correlation = MaskedCorrelation(fixed.texture, fixed.mask, (side, side))
    min_overlap = DENSE_MIN_OVERLAP_M2 / DENSE_CELL_M ** 2
    centre = ((side - 1) / 2.0, (side - 1) / 2.0)
    scored = []
    for turn_deg in np.arange(0.0, 360.0, DENSE_TURN_STEP_DEG):
        turn = cv2.getRotationMatrix2D(centre, float(turn_deg), 1.0)
        texture = cv2.warpAffine(canvas[0], turn, (side, side), flags=cv2.INTER_LINEAR)
        mask = cv2.warpAffine(canvas[1], turn, (side, side), flags=cv2.INTER_NEAREST)
        ncc, overlap = correlation(texture, mask)
        z = np.where(overlap >= min_overlap, ncc * np.sqrt(overlap), -np.inf)
        best = int(np.argmax(z))
        scored.append((float(z.flat[best]), float(turn_deg), np.unravel_index(best, z.shape), turn))
    score, best_deg, (dy, dx), turn = max(scored, key=lambda s: s[0])
    rival = max(s for s, deg, _, _ in scored if abs((deg - best_deg + 180.0) % 360.0 - 180.0) >= DISTINCT_TURN_DEG)
    if not np.isfinite(score) or score <= 0 or rival > DENSE_RIVAL_RATIO * score:
        return None
    # shifts run from -(side - 1) to the fixed table's size - 1; the FFT shape exceeds their span, so an index past the
    # fixed table's size is a negative shift
    height, width = correlation.shape
    shift_x = dx - width if dx >= fixed.texture.shape[1] else dx
    shift_y = dy - height if dy >= fixed.texture.shape[0] else dy
    shift = np.array([[1.0, 0.0, shift_x], [0.0, 1.0, shift_y], [0.0, 0.0, 1.0]])
    to_canvas = np.array([[1.0, 0.0, pad_x], [0.0, 1.0, pad_y], [0.0, 0.0, 1.0]])

    def cells_to_plane(corner: np.ndarray) -> np.ndarray:
        return np.array([[DENSE_CELL_M, 0.0, corner[0]], [0.0, DENSE_CELL_M, corner[1]], [0.0, 0.0, 1.0]])

    on_plane = (cells_to_plane(fixed.corner_m) @ shift @ np.vstack([turn, [0.0, 0.0, 1.0]]) @ to_canvas
                @ np.linalg.inv(cells_to_plane(moving.corner_m)))
    planar = np.eye(4)
    planar[:2, :2], planar[:2, 3] = on_plane[:2, :2], on_plane[:2, 2]
    return fixed.plane_to_camera @ planar @ np.linalg.inv(moving.plane_to_camera)
