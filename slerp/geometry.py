"""3-D geometry of SLeRP: pinhole lifting and projection, Umeyama (no scale) inside RANSAC.

Conventions: a camera frame has x right, y down, z forward (OpenCV). Points are float64 (N, 3) in
metres; pixels are float (N, 2) as (u, v) = (column, row). A rigid transform is a float64 (4, 4)
matrix ``T`` acting on column vectors: ``p' = T[:3, :3] @ p + T[:3, 3]``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (no distortion)."""

    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def matrix(self) -> np.ndarray:
        """K, float64 (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict[str, float]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy}


def lift_pixels(pixels: np.ndarray, depth_m: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) -> (points (N, 3) metres, valid (N,) bool) with the depth of the nearest pixel.

    ``depth_m`` float (H, W) metres, 0 = no depth. Pixels outside the image or without depth are
    invalid (their points are NaN).
    """
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    h, w = depth_m.shape
    cols = np.rint(pixels[:, 0]).astype(np.int64)
    rows = np.rint(pixels[:, 1]).astype(np.int64)
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    z = np.zeros(len(pixels))
    z[inside] = depth_m[rows[inside], cols[inside]]
    valid = inside & (z > 0)
    points = np.full((len(pixels), 3), np.nan)
    points[valid, 0] = (pixels[valid, 0] - intrinsics.cx) * z[valid] / intrinsics.fx
    points[valid, 1] = (pixels[valid, 1] - intrinsics.cy) * z[valid] / intrinsics.fy
    points[valid, 2] = z[valid]
    return points, valid


def lift_mask(mask: np.ndarray, depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Every mask pixel with depth -> points (N, 3) metres (row-major order)."""
    rows, cols = np.nonzero(mask & (depth_m > 0))
    z = depth_m[rows, cols].astype(np.float64)
    x = (cols - intrinsics.cx) * z / intrinsics.fx
    y = (rows - intrinsics.cy) * z / intrinsics.fy
    return np.stack([x, y, z], axis=1)


def project_points(points: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) -> (pixels (N, 2), in_front (N,) bool: z > 0)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    z = points[:, 2]
    in_front = z > 1e-9
    safe = np.where(in_front, z, 1.0)
    u = intrinsics.fx * points[:, 0] / safe + intrinsics.cx
    v = intrinsics.fy * points[:, 1] / safe + intrinsics.cy
    return np.stack([u, v], axis=1), in_front


def projected_mask(points: np.ndarray, intrinsics: Intrinsics, shape: tuple[int, int]) -> np.ndarray:
    """bool (H, W): the pixels hit by the projection of ``points`` (nearest pixel, no hole filling)."""
    mask = np.zeros(shape, bool)
    if len(points) == 0:
        return mask
    pixels, in_front = project_points(points, intrinsics)
    cols = np.rint(pixels[:, 0]).astype(np.int64)
    rows = np.rint(pixels[:, 1]).astype(np.int64)
    keep = in_front & (cols >= 0) & (cols < shape[1]) & (rows >= 0) & (rows < shape[0])
    mask[rows[keep], cols[keep]] = True
    return mask


def apply_transform(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(4, 4) transform applied to points (N, 3) -> (N, 3)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return points @ transform[:3, :3].T + transform[:3, 3]


def umeyama_rigid(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Least-squares rigid transform (rotation + translation, no scale) with ``target ≈ T · source``.

    Umeyama (1991) with the scale fixed to 1: centre both sets, SVD of the cross-covariance
    ``Σ = (target - μ_t)ᵀ (source - μ_s) / N = U D Vᵀ``, ``R = U S Vᵀ`` with ``S = diag(1, 1, det(U Vᵀ))``
    (a proper rotation, never a reflection), ``t = μ_t - R μ_s``. Needs N >= 3 non-collinear points.
    """
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    cov = (target - mu_t).T @ (source - mu_s) / len(source)
    u, _, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    rotation = u @ sign @ vt
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = mu_t - rotation @ mu_s
    return transform


@dataclass
class RigidFit:
    """The result of :func:`ransac_rigid`. ``transform`` is None when the fit failed (``reason`` says why)."""

    transform: np.ndarray | None
    inliers: int
    matches: int
    rmse_m: float | None
    reason: str
    inlier_mask: np.ndarray | None = None


def _non_degenerate(points: np.ndarray, min_spread_m: float) -> bool:
    """True when three points span a triangle (not collinear) whose sides exceed ``min_spread_m``."""
    a, b, c = points
    area2 = np.linalg.norm(np.cross(b - a, c - a))
    sides = (np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(c - b))
    return bool(min(sides) > min_spread_m and area2 > min_spread_m ** 2)


def ransac_rigid(source: np.ndarray, target: np.ndarray, threshold_m: float, min_inliers: int, iterations: int,
                 seed: int, min_spread_m: float = 0.002) -> RigidFit:
    """Robust rigid fit ``target ≈ T · source`` from 3-D correspondences (N, 3) each.

    RANSAC: ``iterations`` minimal samples of 3 correspondences, Umeyama on each, inliers are the
    pairs with ``|T·s - t| < threshold_m`` (metres). The best hypothesis (most inliers, then the lowest
    error) is refitted on its inliers twice. Fewer than ``min_inliers`` inliers is a failed fit
    (``transform`` None with the reason), never an identity.
    """
    source = np.asarray(source, dtype=np.float64).reshape(-1, 3)
    target = np.asarray(target, dtype=np.float64).reshape(-1, 3)
    n = len(source)
    if n < max(3, min_inliers):
        return RigidFit(None, 0, n, None, f"{n} 3-D matches < {max(3, min_inliers)} needed")
    rng = np.random.default_rng(seed)
    best_count, best_error, best_mask = -1, np.inf, None
    for _ in range(iterations):
        pick = rng.choice(n, size=3, replace=False)
        if not (_non_degenerate(source[pick], min_spread_m) and _non_degenerate(target[pick], min_spread_m)):
            continue
        hypothesis = umeyama_rigid(source[pick], target[pick])
        residual = np.linalg.norm(apply_transform(hypothesis, source) - target, axis=1)
        inlier = residual < threshold_m
        count = int(inlier.sum())
        error = float(residual[inlier].mean()) if count else np.inf
        if count > best_count or (count == best_count and error < best_error):
            best_count, best_error, best_mask = count, error, inlier
            if count == n:
                break
    if best_mask is None or best_count < max(3, min_inliers):
        found = max(best_count, 0)
        return RigidFit(None, found, n, None, f"{found} inliers < {max(3, min_inliers)} needed (of {n} 3-D matches, "
                                              f"threshold {threshold_m * 1000:.1f} mm)")
    mask = best_mask
    transform = umeyama_rigid(source[mask], target[mask])
    for _ in range(2):  # refit on the inliers of the refined transform
        residual = np.linalg.norm(apply_transform(transform, source) - target, axis=1)
        refined = residual < threshold_m
        if refined.sum() < max(3, min_inliers):
            break
        mask = refined
        transform = umeyama_rigid(source[mask], target[mask])
    residual = np.linalg.norm(apply_transform(transform, source[mask]) - target[mask], axis=1)
    rmse = float(np.sqrt(np.mean(residual ** 2)))
    return RigidFit(transform, int(mask.sum()), n, rmse, "ok", mask)


def rotation_z(angle_rad: float) -> np.ndarray:
    """(3, 3) rotation about +z."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = translation
    return transform


def invert_transform(transform: np.ndarray) -> np.ndarray:
    inverse = np.eye(4)
    inverse[:3, :3] = transform[:3, :3].T
    inverse[:3, 3] = -transform[:3, :3].T @ transform[:3, 3]
    return inverse


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> unit quaternion (x, y, z, w) with w >= 0 (Shepperd's method)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = float(np.trace(m))
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-12))
        q = np.zeros(4)
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def quaternion_to_rotation(quaternion: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) -> (3, 3) rotation."""
    x, y, z, w = np.asarray(quaternion, dtype=np.float64) / np.linalg.norm(quaternion)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def to_base_frame(transform: np.ndarray, camera_to_base: np.ndarray) -> np.ndarray:
    """A motion in the camera frame as the same motion in the base frame: ``E · T · E⁻¹``."""
    return camera_to_base @ transform @ invert_transform(camera_to_base)
