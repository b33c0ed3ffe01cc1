"""The z-buffer of a ray grid: nearest hit per ray over all primitives, then Lambert + Blinn-Phong shading with shadow maps.

    hits = cast(camera, primitives)                       # t (= camera depth), primitive index, face per pixel
    view = ViewRenderer(camera, static, lighting, centre)  # the still part of a view, cast and shaded once
    frame = view.frame(dynamic)                            # + the moving primitives (object, hand), composited

Each primitive is tested only on the rays of its bounding rectangle (:meth:`footprint`), so a small
object costs a few thousand ray tests. A frame casts only its dynamic primitives and composites them
against the stored static z-buffer (nearest wins, so the result is the same as casting everything);
their shadows come from a second shadow map of the dynamic casters alone.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import cv2
import numpy as np

from datagen.scene3d.camera import OrthoGrid, PinholeCamera
from datagen.scene3d.materials import Lighting

SHADOW_MAP_SIZE = 384
SHADOW_HALF_EXTENT_M = 0.45
SHADOW_STANDOFF_M = 3.0
SHADOW_BIAS_M = 0.002
BACKGROUND_RGB = np.array([0.08, 0.08, 0.09], np.float32)


@dataclass
class Hits:
    """Per ray of a grid (H, W): ``t`` (inf = nothing), ``prim`` (-1 = nothing), ``face``."""

    t: np.ndarray
    prim: np.ndarray
    face: np.ndarray


@dataclass
class Frame:
    """A rendered view: ``rgb`` float32 (H, W, 3) linear, ``depth`` float64 metres (0 = none), ``prim``
    (H, W) primitive index (-1 = none), ``entities`` the entity of each primitive, ``points`` world hit
    points (H, W, 3) (0 where nothing was hit)."""

    rgb: np.ndarray
    depth: np.ndarray
    prim: np.ndarray
    entities: list[str]
    points: np.ndarray

    def mask(self, entity: str) -> np.ndarray:
        """Pixels whose front surface belongs to ``entity`` (exact: the z-buffer's winner)."""
        ids = [k for k, e in enumerate(self.entities) if e == entity]
        return np.isin(self.prim, ids) if ids else np.zeros(self.prim.shape, bool)

    def entity_mask(self, prefix: str) -> np.ndarray:
        """Pixels of every entity whose name starts with ``prefix``."""
        ids = [k for k, e in enumerate(self.entities) if e.startswith(prefix)]
        return np.isin(self.prim, ids) if ids else np.zeros(self.prim.shape, bool)


def cast(grid: Any, primitives: Sequence[Any]) -> Hits:
    """Nearest hit of every ray of ``grid`` (a :class:`PinholeCamera` or :class:`OrthoGrid`)."""
    h, w = grid.shape
    best_t = np.full((h, w), np.inf)
    best_prim = np.full((h, w), -1, np.int16)
    best_face = np.zeros((h, w), np.int16)
    for index, primitive in enumerate(primitives):
        rect = grid.footprint(primitive.corners())
        if rect is None:
            continue
        y0, y1, x0, x1 = rect
        origin, directions = grid.rays(rect)
        t, face = primitive.intersect(origin, directions)
        t = t.reshape(y1 - y0, x1 - x0)
        view_t = best_t[y0:y1, x0:x1]
        closer = t < view_t
        if not closer.any():
            continue
        view_t[closer] = t[closer]
        best_prim[y0:y1, x0:x1][closer] = index
        best_face[y0:y1, x0:x1][closer] = face.reshape(t.shape)[closer]
    return Hits(best_t, best_prim, best_face)


def surfaces(camera: PinholeCamera, hits: Hits, flat: np.ndarray, primitives: Sequence[Any], lighting: Lighting,
             offset: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(albedo (M, 3) float32, unit normals facing the camera (M, 3), world points (M, 3), specular
    highlight (M,)) at the flat pixel indices ``flat``; ``hits.prim - offset`` indexes ``primitives``."""
    directions = camera.directions.reshape(-1, 3)[flat]
    points = camera.origin + hits.t.ravel()[flat, None] * directions
    ids = hits.prim.ravel()[flat] - np.int16(offset)
    faces = hits.face.ravel()[flat]
    order = np.argsort(ids, kind="stable")  # int16 keys: a radix sort
    bounds = np.concatenate([[0], np.cumsum(np.bincount(ids, minlength=len(primitives)))])
    albedo = np.empty((len(flat), 3), np.float32)
    normals = np.empty((len(flat), 3), np.float32)
    gloss = np.zeros(len(flat), np.float32)
    for index, primitive in enumerate(primitives):
        sel = order[bounds[index]:bounds[index + 1]]
        if len(sel) == 0:
            continue
        n, uv = primitive.surface(points[sel], faces[sel])
        albedo[sel] = primitive.material.albedo(uv, faces[sel])
        normals[sel] = n
        gloss[sel] = primitive.material.gloss
    # a surface seen from behind (a thin wall at a grazing angle) is lit like its front
    backward = (normals * directions).sum(axis=1) > 0
    normals[backward] *= -1.0
    to_camera = -directions / np.sqrt((directions * directions).sum(axis=1, keepdims=True))
    return albedo, normals, points, lighting.highlight(normals, to_camera, gloss)


class ShadowMap:
    """Distances from an orthographic grid (rays along -light) to the first caster of ``primitives``."""

    def __init__(self, primitives: Sequence[Any], lighting: Lighting, center: np.ndarray) -> None:
        self.grid = OrthoGrid.toward(center, -lighting.direction, SHADOW_HALF_EXTENT_M, SHADOW_MAP_SIZE, SHADOW_STANDOFF_M)
        casters = [p for p in primitives if p.casts_shadow]
        self.distances = cast(self.grid, casters).t

    def lit(self, uv: np.ndarray, along: np.ndarray) -> np.ndarray:
        """1 where a point (grid coordinates ``uv``, distance ``along``) sees the light, 0 in shadow;
        2x2 percentage-closer filtering softens the edges."""
        lit = np.zeros(len(uv), np.float32)
        base = np.floor(uv).astype(np.int64)
        frac = (uv - base).astype(np.float32)
        size = self.grid.size
        for du, dv in ((0, 0), (1, 0), (0, 1), (1, 1)):
            u = np.clip(base[:, 0] + du, 0, size - 1)
            v = np.clip(base[:, 1] + dv, 0, size - 1)
            weight = (frac[:, 0] if du else 1 - frac[:, 0]) * (frac[:, 1] if dv else 1 - frac[:, 1])
            lit += weight * (self.distances[v, u] >= along - SHADOW_BIAS_M)
        return lit

    def touches(self, cells: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Points (their nearest grid cells) that a caster may shadow (elsewhere none can)."""
        covered = cv2.dilate(np.isfinite(self.distances).view(np.uint8), np.ones((3, 3), np.uint8)) > 0
        return covered[cells]


class ViewRenderer:
    """One camera, one lighting and the static primitives of a view, cast and shaded once."""

    def __init__(self, camera: PinholeCamera, static: Sequence[Any], lighting: Lighting, shadow_center: np.ndarray) -> None:
        self.camera, self.static, self.lighting = camera, list(static), lighting
        self.shadow_center = np.asarray(shadow_center, np.float64)
        self.hits = cast(camera, self.static)
        self.hit_flat = np.flatnonzero(self.hits.prim.ravel() >= 0)
        self.albedo, self.normals, points, self.highlight = surfaces(camera, self.hits, self.hit_flat, self.static, lighting)
        self.static_shadow = ShadowMap(self.static, lighting, self.shadow_center)
        self.uv, self.along = self.static_shadow.grid.coordinates(points)
        size = SHADOW_MAP_SIZE
        self.cells = (np.clip(np.rint(self.uv[:, 1]), 0, size - 1).astype(np.int64),
                      np.clip(np.rint(self.uv[:, 0]), 0, size - 1).astype(np.int64))
        if len(self.hit_flat) == camera.height * camera.width:  # every ray hit something (the usual case)
            self.points = points
        else:
            self.points = np.zeros((camera.height * camera.width, 3))
            self.points[self.hit_flat] = points
        lit = np.ones(len(points), np.float32)  # no caster above a point: nothing to look up
        near = np.flatnonzero(self.static_shadow.touches(self.cells))
        lit[near] = self.static_shadow.lit(self.uv[near], self.along[near])
        self.static_lit = lit
        self.rgb = np.empty((camera.height * camera.width, 3), np.float32)
        self.rgb[:] = BACKGROUND_RGB * lighting.gains.astype(np.float32)
        self.rgb[self.hit_flat] = lighting.shade(self.albedo, self.normals, lit, self.highlight)

    def frame(self, dynamic: Sequence[Any], shade: bool = True, with_points: bool = True) -> Frame:
        """The view with ``dynamic`` primitives added (their indices follow the static ones); ``with_points``
        fills :attr:`Frame.points` (else it stays empty)."""
        camera, n_static = self.camera, len(self.static)
        shape = camera.shape
        dyn = cast(camera, dynamic)
        win = dyn.t < self.hits.t
        t = np.where(win, dyn.t, self.hits.t)
        prim = np.where(win, dyn.prim + n_static, self.hits.prim).astype(np.int16)
        depth = np.where(prim >= 0, t, 0.0)
        entities = [p.entity for p in self.static] + [p.entity for p in dynamic]
        points = self.points.copy() if with_points else np.zeros((0, 3))
        if not shade:
            if with_points and win.any():
                points[win.ravel()] = camera.origin + dyn.t[win][:, None] * camera.directions[win]
            return Frame(np.zeros((*shape, 3), np.float32), depth, prim, entities, points.reshape(*shape, 3) if with_points else points)
        rgb = self.rgb.copy()
        shadow = ShadowMap(dynamic, self.lighting, self.shadow_center) if dynamic else None
        if shadow is not None:  # the dynamic casters' shadows on the static surfaces
            near = np.flatnonzero(shadow.touches(self.cells))
            rows = self.hit_flat[near]
            lit = self.static_lit[near] * shadow.lit(self.uv[near], self.along[near])
            rgb[rows] = self.lighting.shade(self.albedo[near], self.normals[near], lit, self.highlight[near])
        won = np.flatnonzero(win.ravel())
        if len(won):
            merged = Hits(np.where(win, dyn.t, np.inf), np.where(win, dyn.prim, -1), dyn.face)
            albedo, normals, p, highlight = surfaces(camera, merged, won, dynamic, self.lighting)
            uv, along = self.static_shadow.grid.coordinates(p)
            lit = self.static_shadow.lit(uv, along)
            if shadow is not None:
                lit = lit * shadow.lit(uv, along)
            rgb[won] = self.lighting.shade(albedo, normals, lit, highlight)
            if with_points:
                points[won] = p
        return Frame(rgb.reshape(*shape, 3), depth, prim, entities, points.reshape(*shape, 3) if with_points else points)
