"""The drawing surface of a pick object: a shaded RGBA patch, and the helpers every kind uses."""
from __future__ import annotations

from typing import Callable

import cv2
import numpy as np

from datagen.render.draw import (
    Color,
    Light,
    apply_shading,
    dome_height,
    poly_coverage,
    shade,
    value_noise,
)
from datagen.render.scene import Sprite


class Patch:
    """A local RGBA patch around (cx, cy) with half-size ``radius`` px; parts are shaded and
    composited in order. Points passed to the part methods are in scene coordinates."""

    def __init__(self, cx: float, cy: float, rx: float, ry: float, light: Light, rng: np.random.Generator) -> None:
        self.x0, self.y0 = int(np.floor(cx - rx - 3)), int(np.floor(cy - ry - 3))
        self.w, self.h = int(np.ceil(2 * rx + 6)), int(np.ceil(2 * ry + 6))
        self.color = np.zeros((self.h, self.w, 3), np.float32)
        self.alpha = np.zeros((self.h, self.w), np.float32)
        self.light, self.rng = light, rng
        self.rise = 0.0  # px the top of a standing object appears above its base (oblique view)

    @property
    def shape(self) -> tuple[int, int]:
        return self.h, self.w

    def cover(self, *polygons: np.ndarray) -> np.ndarray:
        return poly_coverage(self.shape, [np.asarray(p) - (self.x0, self.y0) for p in polygons])

    def grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Scene coordinates (x, y) of every patch pixel centre."""
        yy, xx = np.mgrid[0:self.h, 0:self.w].astype(np.float32)
        return xx + self.x0, yy + self.y0

    def _box(self, coverage: np.ndarray, pad: int = 2) -> tuple[slice, slice] | None:
        """Bounding rows/cols of a coverage map (padded): parts are shaded only there (speed)."""
        x, y, w, h = cv2.boundingRect((coverage > 0).astype(np.uint8))
        if w == 0 or h == 0:
            return None
        return slice(max(0, y - pad), min(self.h, y + h + pad)), slice(max(0, x - pad), min(self.w, x + w + pad))

    def part(
        self,
        coverage: np.ndarray,
        albedo: Color | np.ndarray,
        height: np.ndarray | None = None,
        specular: float = 0.1,
        shininess: float = 20.0,
        dome: float | None = None,
    ) -> None:
        """Shade ``albedo`` with ``height`` (or a dome of radius ``dome`` px) and composite it."""
        box = self._box(coverage)
        if box is None:
            return
        cov = coverage[box]
        if height is None:
            radius = dome if dome is not None else 3.0
            hmap = dome_height(cov, abs(radius), radius)
        else:
            hmap = np.broadcast_to(np.asarray(height, np.float32), self.shape)[box]
        factor, spec = shade(hmap, self.light, specular, shininess)
        alb = np.asarray(albedo, np.float32)
        base = alb[box] if alb.ndim == 3 else np.broadcast_to(alb, cov.shape + (3,))
        rgb = apply_shading(base, factor, spec)
        keep = 1.0 - cov
        self.color[box] = rgb * cov[..., None] + self.color[box] * keep[..., None]
        self.alpha[box] = cov + self.alpha[box] * keep

    def flat(self, coverage: np.ndarray, albedo: Color | np.ndarray) -> None:
        """Composite an unshaded decal (print, label, liquid surface)."""
        box = self._box(coverage)
        if box is None:
            return
        cov = coverage[box]
        alb = np.asarray(albedo, np.float32)
        base = alb[box] if alb.ndim == 3 else np.broadcast_to(alb, cov.shape + (3,))
        keep = 1.0 - cov
        self.color[box] = base * cov[..., None] + self.color[box] * keep[..., None]
        self.alpha[box] = cov + self.alpha[box] * keep

    def ellipse_height(self, cx: float, cy: float, rx: float, ry: float, angle_deg: float, height: float) -> np.ndarray:
        """Analytic ellipsoid height (h, w): smooth normals for eggs, fruit, beads (no facets)."""
        xx, yy = self.grid()
        a = np.deg2rad(angle_deg)
        u = (np.cos(a) * (xx - cx) + np.sin(a) * (yy - cy)) / max(rx, 1e-3)
        v = (-np.sin(a) * (xx - cx) + np.cos(a) * (yy - cy)) / max(ry, 1e-3)
        return (height * np.sqrt(np.clip(1.0 - u * u - v * v, 0.0, 1.0))).astype(np.float32)

    def sprite(self) -> Sprite:
        # straight colour: the parts were composited premultiplied-by-coverage onto transparent
        straight = np.where(self.alpha[..., None] > 1e-4, self.color / np.maximum(self.alpha, 1e-4)[..., None], 0.0)
        return Sprite(self.y0, self.x0, np.clip(straight, 0, 1).astype(np.float32), self.alpha)


def noise_tint(patch: Patch, color: Color, amount: float, cell: float) -> np.ndarray:
    n = value_noise(patch.rng, patch.shape, cell, 2)
    return np.clip(np.asarray(color, np.float32) * (1.0 + amount * n[..., None]), 0, 1)


def axis_frame(cx: float, cy: float, ang: float) -> Callable[[float, float], tuple[float, float]]:
    """Local (u along the object, v across) -> scene (x, y)."""
    a = np.deg2rad(ang)
    ca, sa = np.cos(a), np.sin(a)
    return lambda u, v: (cx + ca * u - sa * v, cy + sa * u + ca * v)
