"""OpenCV SIFT keypoints and descriptor matching (ratio test, mutual check), shared by the
``sift`` matcher and the ``classical`` re-identification."""
from __future__ import annotations

import cv2
import numpy as np

from slotnet.imageio import to_gray

CONTRAST_THRESHOLD = 0.02  # half OpenCV's default: more keypoints on the low-contrast prints of small objects


def sift_features(image: np.ndarray, mask: np.ndarray | None = None, max_features: int = 4000,
                  min_side: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """RGB uint8 (H, W, 3) (or gray) -> (keypoints float32 (N, 2) as (u, v) in ``image`` px, descriptors float32 (N, 128)).

    An image whose longer side is under ``min_side`` is upsampled first (small patches give few keypoints).
    """
    gray = to_gray(image) if image.ndim == 3 else image
    scale = 1.0
    if min_side and max(gray.shape) < min_side:
        scale = min_side / max(gray.shape)
        gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
        if mask is not None:
            mask = cv2.resize(mask.astype(np.uint8), (gray.shape[1], gray.shape[0]), interpolation=cv2.INTER_NEAREST) > 0
    sift = cv2.SIFT_create(nfeatures=int(max_features), contrastThreshold=CONTRAST_THRESHOLD)
    keypoints, descriptors = sift.detectAndCompute(gray, None if mask is None else mask.astype(np.uint8) * 255)
    if descriptors is None or not keypoints:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    # keypoint centres are pixel-centre based: map back with (p + 0.5) / scale - 0.5
    points = (np.array([k.pt for k in keypoints], np.float32) + 0.5) / scale - 0.5
    return points, descriptors.astype(np.float32)


def match_descriptors(desc_a: np.ndarray, desc_b: np.ndarray, ratio: float, mutual: bool) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) of matches A->B passing Lowe's ratio test (and, if ``mutual``, B->A nearest agrees).

    Returns (index_a (M,), distance (M,)) pairs as two arrays stacked: ``pairs`` int (M, 2), ``distances`` (M,).
    """
    if len(desc_a) < 1 or len(desc_b) < 2:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    knn = matcher.knnMatch(desc_a, desc_b, k=2)
    pairs, distances = [], []
    for candidates in knn:
        if len(candidates) < 2:
            continue
        best, second = candidates
        if best.distance < ratio * second.distance:
            pairs.append((best.queryIdx, best.trainIdx))
            distances.append(best.distance)
    if not pairs:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    pair_array = np.array(pairs, np.int64)
    dist_array = np.array(distances)
    if mutual:
        back = matcher.match(desc_b, desc_a)
        nearest_a = np.full(len(desc_b), -1, np.int64)
        for m in back:
            nearest_a[m.queryIdx] = m.trainIdx
        keep = nearest_a[pair_array[:, 1]] == pair_array[:, 0]
        pair_array, dist_array = pair_array[keep], dist_array[keep]
    return pair_array, dist_array
