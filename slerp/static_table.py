"""The static scene between two RGB-D views: the camera motion matched on the bare table alone.

SIFT keypoints of the bare table (at STATIC_SCALE: the table's texture is coarse, and SIFT's cost goes with the
pixels) are matched across the views, lifted to 3-D and fitted rigidly by RANSAC (:func:`table_motion`). A table
whose texture repeats turned (checks, tiles, dots, stripes, a texture repeated mirrored both ways) gives no motion
(:func:`turned_self_similarity`): a match lands on a point's turned twin as readily as on the point, and from a
camera across the table more readily (such matches fit the motion turned by 180 degrees).

(Matching the tables rectified onto their planes, seen from above, instead was tried on tuning seed 22500: it found
the motion in one more `view` scene of 16 and in two fewer `occupancy` scenes, at about twice the cost.)
"""
from __future__ import annotations

import cv2
import numpy as np

from slerp.features import match_descriptors, sift_features
from slerp.geometry import ransac_rigid
from slerp.tabletop import Tabletop, plane_basis

TABLE_BAND_M = 0.004  # table pixels: this close to the plane, away from everything standing on it
STATIC_SCALE = 0.5
STATIC_FEATURES = 1000
STATIC_MIN_INLIERS = 10  # a plain table gives few matches; with the normal check below, 10 inliers within 6 mm were right to 0.5 deg
STATIC_ITERATIONS = 150
STATIC_INLIER_M = 0.006
STATIC_NORMAL_DEG = 6.0  # the static motion must carry one table normal onto the other within this
SELF_TWIN_APART_M = 0.02  # a feature's twin in its own view lies at least this far from it (not the same blob again)
DISTINCT_TURN_DEG = 45.0  # a self-similarity turned past this makes the motion's turn a guess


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


def table_motion(source: tuple[np.ndarray, Tabletop], target: tuple[np.ndarray, Tabletop], seed: int = 0) -> np.ndarray | None:
    """The camera motion ``p_target = S · p_source`` for points that stay put, from the bare table of each
    (image, tabletop) view; None when the tables do not match (too few consistent matches) or when either texture
    repeats turned (:func:`turned_self_similarity`)."""
    (points_a, desc_a), (points_b, desc_b) = table_features(*source), table_features(*target)
    pairs, _ = match_descriptors(desc_a, desc_b, 0.8, True)
    if len(pairs) < STATIC_MIN_INLIERS:
        return None
    fit = ransac_rigid(points_a[pairs[:, 0]], points_b[pairs[:, 1]], STATIC_INLIER_M, STATIC_MIN_INLIERS, STATIC_ITERATIONS, seed)
    if fit.transform is None:
        return None
    normals = source[1].plane.normal, target[1].plane.normal
    if np.degrees(np.arccos(np.clip((fit.transform[:3, :3] @ normals[0]) @ normals[1], -1.0, 1.0))) >= STATIC_NORMAL_DEG:
        return None
    for normal, points, descriptors in ((normals[0], points_a, desc_a), (normals[1], points_b, desc_b)):
        if turned_self_similarity(normal, points, descriptors, seed) is not None:
            return None
    return fit.transform
