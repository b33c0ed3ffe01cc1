"""OpenCV SIFT keypoints and descriptor matching (ratio test, mutual check), shared by the
``sift`` matcher and the ``classical`` re-identification."""
from __future__ import annotations

import cv2
import numpy as np

from slotnet.imageio import to_gray


def sift_features(image: np.ndarray, mask: np.ndarray | None = None, max_features: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """RGB uint8 (H, W, 3) (or gray) -> (keypoints float32 (N, 2) as (u, v), descriptors float32 (N, 128))."""
    gray = to_gray(image) if image.ndim == 3 else image
    sift = cv2.SIFT_create(nfeatures=int(max_features))
    keypoints, descriptors = sift.detectAndCompute(gray, None if mask is None else mask.astype(np.uint8) * 255)
    if descriptors is None or not keypoints:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    points = np.array([k.pt for k in keypoints], np.float32)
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
