"""Ray grids: a pinhole camera (one ray per pixel) and an orthographic grid (the light's shadow map).

World frame: z up, metres, the table is the plane z = 0. A camera frame has OpenCV axes (x right,
y down, z forward). A pinhole ray of pixel (u, v) goes through the pixel centre at integer (u, v)
and its direction has camera-frame z component 1, so the ray parameter t of a hit IS the hit's
camera depth (what a depth sensor reports). A grid also gives, for a set of world points, the
rectangle of rays that can see them (culling by a primitive's bounding corners).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

Rect = tuple[int, int, int, int]  # rows y0:y1, columns x0:x1


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """Intrinsics in pixels, the image size, and the camera -> world 4x4 (OpenCV axes)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    camera_to_world: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    @property
    def world_to_camera(self) -> np.ndarray:
        rotation, position = self.camera_to_world[:3, :3], self.camera_to_world[:3, 3]
        out = np.eye(4)
        out[:3, :3] = rotation.T
        out[:3, 3] = -rotation.T @ position
        return out

    def intrinsics_dict(self) -> dict[str, float]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy}

    def full_rect(self) -> Rect:
        return (0, self.height, 0, self.width)

    @cached_property
    def directions(self) -> np.ndarray:
        """World ray direction of every pixel (H, W, 3), camera-frame z component 1."""
        rotation = self.camera_to_world[:3, :3]
        across = ((np.arange(self.width) - self.cx) / self.fx)[:, None] * rotation[:, 0]
        down = ((np.arange(self.height) - self.cy) / self.fy)[:, None] * rotation[:, 1]
        return down[:, None, :] + (across + rotation[:, 2])[None, :, :]

    @property
    def origin(self) -> np.ndarray:
        return self.camera_to_world[:3, 3]

    def rays(self, rect: Rect) -> tuple[np.ndarray, np.ndarray]:
        """(origin (3,), directions (n, 3) world) of the pixels in ``rect``, row-major."""
        y0, y1, x0, x1 = rect
        return self.origin.copy(), self.directions[y0:y1, x0:x1].reshape(-1, 3)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) -> (pixels (N, 2) as (u, v), camera depth (N,))."""
        local = (points - self.camera_to_world[:3, 3]) @ self.camera_to_world[:3, :3]
        z = local[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            pixels = np.stack([self.fx * local[:, 0] / z + self.cx, self.fy * local[:, 1] / z + self.cy], axis=1)
        return pixels, z

    def footprint(self, corners: np.ndarray | None) -> Rect | None:
        """The pixel rectangle that can see the convex hull of ``corners`` (None: unbounded, the whole image);
        None when nothing of it is in view."""
        if corners is None:
            return self.full_rect()
        pixels, z = self.project(corners)
        if (z <= 1e-6).any():
            return None if (z <= 1e-6).all() else self.full_rect()
        return _clip_rect(pixels, self.height, self.width)

    def in_view(self, points: np.ndarray, margin_px: float) -> bool:
        pixels, z = self.project(points)
        return bool((z > 0.05).all() and (pixels[:, 0] >= margin_px).all() and (pixels[:, 0] <= self.width - 1 - margin_px).all()
                    and (pixels[:, 1] >= margin_px).all() and (pixels[:, 1] <= self.height - 1 - margin_px).all())


def _clip_rect(pixels: np.ndarray, height: int, width: int) -> Rect | None:
    x0 = max(0, int(np.floor(pixels[:, 0].min())) - 1)
    x1 = min(width, int(np.ceil(pixels[:, 0].max())) + 2)
    y0 = max(0, int(np.floor(pixels[:, 1].min())) - 1)
    y1 = min(height, int(np.ceil(pixels[:, 1].max())) + 2)
    return (y0, y1, x0, x1) if x0 < x1 and y0 < y1 else None


@dataclass(frozen=True)
class OrthoGrid:
    """Parallel rays along ``direction`` (unit, world) from a plane through ``center`` offset by
    ``-standoff * direction``; cells of ``cell_m`` on a ``size`` x ``size`` grid (the shadow map)."""

    center: np.ndarray
    direction: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    cell_m: float
    size: int
    standoff: float

    @classmethod
    def toward(cls, center: np.ndarray, direction: np.ndarray, half_extent_m: float, size: int, standoff: float) -> OrthoGrid:
        direction = direction / np.linalg.norm(direction)
        helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        axis_u = np.cross(direction, helper)
        axis_u /= np.linalg.norm(axis_u)
        axis_v = np.cross(direction, axis_u)
        return cls(np.asarray(center, np.float64), direction, axis_u, axis_v, 2.0 * half_extent_m / size, size, standoff)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.size, self.size)

    def full_rect(self) -> Rect:
        return (0, self.size, 0, self.size)

    def coordinates(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points -> (grid (u, v) in cells, continuous (N, 2); distance along the rays from the grid plane (N,))."""
        rel = points - self.center
        half = self.size / 2.0
        uv = np.stack([rel @ self.axis_u / self.cell_m + half - 0.5, rel @ self.axis_v / self.cell_m + half - 0.5], axis=1)
        return uv, rel @ self.direction + self.standoff

    def rays(self, rect: Rect) -> tuple[np.ndarray, np.ndarray]:
        y0, y1, x0, x1 = rect
        half = self.size / 2.0
        u, v = np.meshgrid((np.arange(x0, x1) + 0.5 - half) * self.cell_m, (np.arange(y0, y1) + 0.5 - half) * self.cell_m)
        origins = (self.center - self.standoff * self.direction) + u.reshape(-1, 1) * self.axis_u + v.reshape(-1, 1) * self.axis_v
        return origins, np.broadcast_to(self.direction, origins.shape)

    def footprint(self, corners: np.ndarray | None) -> Rect | None:
        if corners is None:
            return self.full_rect()
        uv, _ = self.coordinates(corners)
        return _clip_rect(uv, self.size, self.size)


def look_at(position: np.ndarray, target: np.ndarray, roll_rad: float = 0.0) -> np.ndarray:
    """Camera -> world 4x4 for a camera at ``position`` looking at ``target`` (world z up), rolled about its axis."""
    forward = np.asarray(target, np.float64) - np.asarray(position, np.float64)
    forward /= np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0])
    if abs(forward @ up) > 0.999:  # straight down: any right vector will do
        up = np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    right, down = c * right + s * down, -s * right + c * down
    out = np.eye(4)
    out[:3, :3] = np.stack([right, down, forward], axis=1)
    out[:3, 3] = position
    return out
