"""Analytic ray-primitive intersections, vectorised over rays.

Every primitive answers ``intersect(origin, directions) -> (t, face)`` (t = inf where missed; the
ray parameter of the first entry into the solid, t > 0) and ``surface(points, face) -> (normals, uv)``
(world normals, texture coordinates in metres). Rays need not be unit length. ``corners()`` bound
the primitive for culling (None: unbounded). Solids are closed; a ray starting inside one misses it.

* :class:`TablePlane` - the table top z = 0, a square of ``half_extent`` metres;
* :class:`Box` - an oriented box (slab test in its own frame), faces 0..5 = +x, -x, +y, -y, +z, -z;
* :class:`Cylinder` - upright in its own frame (axis z), faces 0 side, 1 top, 2 bottom;
* :class:`PerforatedSlab` - a box with vertical through-holes (rectangular or round): the walls of a
  tray's cavities; faces 0..5 as a box, 6 + k the inner wall of hole k;
* :class:`Capsule` - a segment swept by a sphere (hand and arm), face 0.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from datagen.scene3d.materials import Material

EPS_T = 1e-9
_AXES_UV = ((1, 2), (1, 2), (0, 2), (0, 2), (0, 1), (0, 1))  # box face -> the two in-face local axes


def _to_local(pose: np.ndarray, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rotation, center = pose[:3, :3], pose[:3, 3]
    return (origin - center) @ rotation, directions @ rotation


def _slab(lo: np.ndarray, hi: np.ndarray, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entry / exit t of the axis-aligned box [lo, hi] (per axis of the last dimension), and the entry axis."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (lo - o) * inv
        t2 = (hi - o) * inv
    near = np.fmin(t1, t2)
    far = np.fmax(t1, t2)
    return near.max(axis=-1), far.min(axis=-1), near.argmax(axis=-1)


@dataclass
class Primitive:
    """Shared fields: what it belongs to (``entity``, e.g. ``object``, ``tray``, ``hand``) and its material."""

    entity: str
    material: Material
    casts_shadow: bool = field(default=True, kw_only=True)


@dataclass
class TablePlane(Primitive):
    half_extent: float = field(kw_only=True)
    casts_shadow: bool = field(default=False, kw_only=True)

    def corners(self) -> np.ndarray | None:
        return None

    def intersect(self, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        oz = origin[..., 2] if origin.ndim > 1 else origin[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -oz / directions[:, 2]
        point_x = (origin[..., 0] if origin.ndim > 1 else origin[0]) + t * directions[:, 0]
        point_y = (origin[..., 1] if origin.ndim > 1 else origin[1]) + t * directions[:, 1]
        hit = (t > EPS_T) & (np.abs(point_x) <= self.half_extent) & (np.abs(point_y) <= self.half_extent) & (oz > 0)
        return np.where(hit, t, np.inf), np.zeros(len(t), np.int16)

    def surface(self, points: np.ndarray, face: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        normals = np.zeros_like(points)
        normals[:, 2] = 1.0
        return normals, points[:, :2]  # texture coordinates: the world x, y (the material sets where its texture starts)


@dataclass
class Box(Primitive):
    pose: np.ndarray = field(kw_only=True)  # local -> world, the box centre at the local origin
    half: np.ndarray = field(kw_only=True)  # half extents (3,)

    def corners(self) -> np.ndarray:
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)
        return (signs * self.half) @ self.pose[:3, :3].T + self.pose[:3, 3]

    def intersect(self, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        o, d = _to_local(self.pose, origin, directions)
        near, far, axis = _slab(-self.half, self.half, o, d)
        hit = (near <= far) & (near > EPS_T)
        entering_negative = np.take_along_axis(d, axis[:, None], axis=1)[:, 0] > 0
        face = (2 * axis + entering_negative).astype(np.int16)
        return np.where(hit, near, np.inf), face

    def surface(self, points: np.ndarray, face: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rotation = self.pose[:3, :3]
        local = (points - self.pose[:3, 3]) @ rotation + self.half
        axis = face // 2
        sign = np.where(face % 2 == 0, 1.0, -1.0)
        normals = rotation[:, axis].T * sign[:, None]
        uv_axes = np.array(_AXES_UV)[face]
        uv = np.take_along_axis(local, uv_axes, axis=1)
        return normals, uv


@dataclass
class Cylinder(Primitive):
    pose: np.ndarray = field(kw_only=True)  # local -> world, axis = local z, centre at the origin
    radius: float = field(kw_only=True)
    half_height: float = field(kw_only=True)

    def corners(self) -> np.ndarray:
        half = np.array([self.radius, self.radius, self.half_height])
        return Box(self.entity, self.material, pose=self.pose, half=half).corners()

    def intersect(self, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        o, d = _to_local(self.pose, origin, directions)
        enter, leave, ok = _circle_interval(o, d, 0.0, 0.0, self.radius)
        with np.errstate(divide="ignore", invalid="ignore"):
            z1 = (-self.half_height - o[..., 2]) / d[:, 2]
            z2 = (self.half_height - o[..., 2]) / d[:, 2]
        z_near, z_far = np.fmin(z1, z2), np.fmax(z1, z2)
        vertical_inside = np.abs(d[:, 2]) < 1e-15
        z_near = np.where(vertical_inside, -np.inf, z_near)
        z_far = np.where(vertical_inside, np.where(np.abs(o[..., 2]) <= self.half_height, np.inf, -np.inf), z_far)
        near, far = np.maximum(enter, z_near), np.minimum(leave, z_far)
        hit = ok & (near <= far) & (near > EPS_T)
        face = np.where(enter >= z_near, 0, np.where(d[:, 2] < 0, 1, 2)).astype(np.int16)
        return np.where(hit, near, np.inf), face

    def surface(self, points: np.ndarray, face: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rotation = self.pose[:3, :3]
        local = (points - self.pose[:3, 3]) @ rotation
        normal_local = np.zeros_like(local)
        side = face == 0
        normal_local[side, :2] = local[side, :2] / self.radius
        normal_local[face == 1, 2] = 1.0
        normal_local[face == 2, 2] = -1.0
        angle = np.arctan2(local[:, 1], local[:, 0]) + np.pi
        uv = np.where(side[:, None], np.stack([angle * self.radius, local[:, 2] + self.half_height], axis=1),
                      local[:, :2] + self.radius)
        return normal_local @ rotation.T, uv


def _circle_interval(o: np.ndarray, d: np.ndarray, cx: np.ndarray | float, cy: np.ndarray | float,
                     radius: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t interval inside the infinite vertical cylinder(s) around (cx, cy); vertical rays inside give (-inf, inf).

    Broadcasts over holes when the centre / radius arrays have a trailing hole axis (o, d then (n, 1, 3))."""
    ox, oy = o[..., 0] - cx, o[..., 1] - cy
    dx, dy = d[..., 0], d[..., 1]
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - a * c
    flat = a < 1e-18
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.maximum(disc, 0.0))
        enter = np.where(flat, -np.inf, (-b - root) / a)
        leave = np.where(flat, np.inf, (-b + root) / a)
    ok = np.where(flat, c <= 0, disc >= 0)
    return enter, leave, ok


@dataclass
class PerforatedSlab(Primitive):
    """A box with vertical through-holes: ``rect_holes`` (k, 4) rows (cx, cy, half_x, half_y), ``round_holes``
    (k, 3) rows (cx, cy, r), in the slab's frame. Holes must be disjoint and inside the slab."""

    pose: np.ndarray = field(kw_only=True)
    half: np.ndarray = field(kw_only=True)
    rect_holes: np.ndarray = field(kw_only=True)
    round_holes: np.ndarray = field(kw_only=True)

    def corners(self) -> np.ndarray:
        return Box(self.entity, self.material, pose=self.pose, half=self.half).corners()

    def _holes(self) -> list[tuple[str, np.ndarray]]:
        return [("rect", h) for h in self.rect_holes] + [("round", h) for h in self.round_holes]

    def intersect(self, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        o, d = _to_local(self.pose, origin, directions)
        near, far, axis = _slab(-self.half, self.half, o, d)
        entering_negative = np.take_along_axis(d, axis[:, None], axis=1)[:, 0] > 0
        face = (2 * axis + entering_negative).astype(np.int16)
        hit = (near <= far) & (near > EPS_T)
        t = np.where(hit, near, np.inf)
        # a ray that enters through the top (or bottom) face inside a hole's outline goes down the hole and
        # meets its wall, or leaves through the other opening (a miss); holes are disjoint and inside the slab
        rows = np.flatnonzero(hit & (axis == 2))
        o_rows = o if o.ndim == 1 else o[rows]
        entry = o_rows + near[rows, None] * d[rows]
        for k, (kind, hole) in enumerate(self._holes()):
            dx, dy = entry[:, 0] - hole[0], entry[:, 1] - hole[1]
            if kind == "rect":
                inside = (np.abs(dx) < hole[2]) & (np.abs(dy) < hole[3])
            else:
                inside = dx * dx + dy * dy < hole[2] * hole[2]
            if not inside.any():
                continue
            sel = rows[inside]
            o_sel = o if o.ndim == 1 else o[sel]
            if kind == "rect":
                lo = np.array([hole[0] - hole[2], hole[1] - hole[3], -np.inf])
                hi = np.array([hole[0] + hole[2], hole[1] + hole[3], np.inf])
                _, leave, _ = _slab(lo, hi, o_sel, d[sel])
            else:
                _, leave, _ = _circle_interval(o_sel, d[sel], hole[0], hole[1], hole[2])
            t[sel] = np.where(leave <= far[sel], leave, np.inf)
            face[sel] = 6 + k
        return t, face

    def surface(self, points: np.ndarray, face: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rotation = self.pose[:3, :3]
        local = (points - self.pose[:3, 3]) @ rotation
        box_face = face < 6
        normal_local = np.zeros_like(local)
        bf = face[box_face]
        normal_local[box_face, (bf // 2)] = np.where(bf % 2 == 0, 1.0, -1.0)
        uv = np.take_along_axis(local + self.half, np.array(_AXES_UV)[np.minimum(face, 5)], axis=1)
        hole = face - 6
        n_rect = len(self.rect_holes)
        for k in np.unique(hole[~box_face]):
            sel = hole == k
            p = local[sel]
            if k < n_rect:
                cx, cy, hx, hy = self.rect_holes[k]
                rel = np.stack([(p[:, 0] - cx) / hx, (p[:, 1] - cy) / hy], axis=1)
                axis = np.abs(rel).argmax(axis=1)
                n = np.zeros((len(p), 3))
                n[np.arange(len(p)), axis] = -np.sign(rel[np.arange(len(p)), axis])
                uv[sel] = np.stack([np.where(axis == 0, p[:, 1], p[:, 0]), p[:, 2] + self.half[2]], axis=1)
            else:
                cx, cy, r = self.round_holes[k - n_rect]
                n = np.zeros((len(p), 3))
                n[:, 0], n[:, 1] = -(p[:, 0] - cx) / r, -(p[:, 1] - cy) / r
                uv[sel] = np.stack([np.arctan2(p[:, 1] - cy, p[:, 0] - cx) * r, p[:, 2] + self.half[2]], axis=1)
            normal_local[sel] = n
        return normal_local @ rotation.T, uv


@dataclass
class Capsule(Primitive):
    start: np.ndarray = field(kw_only=True)  # world (3,)
    end: np.ndarray = field(kw_only=True)
    radius: float = field(kw_only=True)

    def corners(self) -> np.ndarray:
        lo = np.minimum(self.start, self.end) - self.radius
        hi = np.maximum(self.start, self.end) + self.radius
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])

    def intersect(self, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.full(len(directions), np.inf)
        # only rays that pass the bounding sphere get the full test
        centre = (self.start + self.end) / 2
        bound = np.linalg.norm(self.end - self.start) / 2 + self.radius
        oc = origin - centre
        dd = (directions * directions).sum(axis=1)
        proj = directions @ oc if oc.ndim == 1 else (directions * oc).sum(axis=1)
        ococ = oc @ oc if oc.ndim == 1 else (oc * oc).sum(axis=1)
        near = np.flatnonzero(proj * proj - dd * (ococ - bound * bound) >= 0)
        if len(near):
            t[near] = self._exact(origin if origin.ndim == 1 else origin[near], directions[near], dd[near])
        return t, np.zeros(len(directions), np.int16)

    def _exact(self, origin: np.ndarray, d: np.ndarray, dd: np.ndarray) -> np.ndarray:
        """The first entry t into the capsule (body or end spheres), inf where missed."""
        ba = self.end - self.start
        oa = origin - self.start
        r2 = self.radius ** 2
        baba = ba @ ba
        bard = d @ ba
        baoa = oa @ ba if oa.ndim > 1 else np.full(len(d), oa @ ba)
        rdoa = (d * oa).sum(axis=-1) if oa.ndim > 1 else d @ oa
        oaoa = (oa * oa).sum(axis=-1) if oa.ndim > 1 else np.full(len(d), oa @ oa)
        a = baba * dd - bard * bard
        b = baba * rdoa - baoa * bard
        c = baba * oaoa - baoa * baoa - r2 * baba
        h = b * b - a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            t_body = (-b - np.sqrt(np.maximum(h, 0.0))) / a
        y = baoa + t_body * bard
        body = (h >= 0) & (y > 0) & (y < baba) & (a > 1e-18)
        t_best = np.where(body, t_body, np.inf)
        for centre in (self.start, self.end):  # the end spheres (the nearer valid one)
            oc = origin - centre
            bc = (d * oc).sum(axis=-1) if oc.ndim > 1 else d @ oc
            cc = (oc * oc).sum(axis=-1) if oc.ndim > 1 else np.full(len(d), oc @ oc)
            hc = bc * bc - dd * (cc - r2)
            t_cap = (-bc - np.sqrt(np.maximum(hc, 0.0))) / dd
            t_best = np.where((hc >= 0) & (t_cap < t_best) & ~body, t_cap, t_best)
        return np.where(np.isfinite(t_best) & (t_best > EPS_T), t_best, np.inf)

    def surface(self, points: np.ndarray, face: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ba = self.end - self.start
        s = np.clip(((points - self.start) @ ba) / (ba @ ba), 0.0, 1.0)
        normals = (points - (self.start + s[:, None] * ba)) / self.radius
        return normals, np.stack([s * np.sqrt(ba @ ba), np.zeros(len(s))], axis=1)
