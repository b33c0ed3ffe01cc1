"""Trays with identical repeated slots, in the tray's own frame (origin at the centre of its footprint on
the table, z up).

* ``cavity``: a base slab plus a perforated slab on top (:class:`PerforatedSlab`): a grid of recessed
  rectangular or round cavities whose walls hide the lower part of a placed object;
* ``seats``: flat seats without a cavity, thin coaster-like squares or discs of another colour, on a
  board or straight on the table.

A slot is its footprint (rectangle or disc) at the height of its floor (cavity floor or seat top).

Some trays carry a detail at one end of the long side that breaks the symmetry of the slot layout, as
real trays do (:func:`sample_details`): a printed sticker on the rim (colour only), a wider end with a
label on it, or a grip handle sticking out (shape and colour). The others stay plain and symmetric.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datagen.scene3d.materials import Material, plain_material, textured_material
from datagen.scene3d.primitives import Box, Cylinder, PerforatedSlab, Primitive

TRAY_ENTITY = "tray"
FOOTPRINT_EPS_M = 1e-6
STICKER_THICKNESS_M = 0.0004
DETAIL_RATES = (("sticker", 0.15), ("label_end", 0.15), ("handle", 0.10))  # the rest: no detail


def pose_xy_yaw(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.eye(4)
    out[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    out[:3, 3] = [x, y, z]
    return out


@dataclass(frozen=True)
class TrayDetail:
    """A box in the tray frame: centre (x, y), half sizes (x, y), from ``z0`` to ``z1`` above the table."""

    kind: str  # "sticker" | "label_end" | "handle" (what it is part of)
    center: tuple[float, float]
    half: tuple[float, float]
    z0: float
    z1: float
    material: Material

    def primitive(self, pose: np.ndarray) -> Box:
        z = 0.5 * (self.z0 + self.z1)
        return Box(TRAY_ENTITY, self.material, pose=pose @ pose_xy_yaw(self.center[0], self.center[1], z, 0),
                   half=np.array([self.half[0], self.half[1], 0.5 * (self.z1 - self.z0)]))


@dataclass
class Tray:
    kind: str  # "cavity" | "seats"
    shape: str  # slot shape: "rect" | "round"
    centers: np.ndarray  # (K, 2) slot centres in the tray frame
    slot_half: np.ndarray  # (2,) half sizes of a rectangular slot, or (r, r) of a round one
    half_size: np.ndarray  # (2,) half footprint of the tray (board / slabs) or of the seat group
    floor_z: float  # slot floor (cavity floor, seat top) above the table
    top_z: float  # highest tray surface (the rim of the walls, or the seat top)
    base_thickness: float
    board: bool
    material: Material
    seat_material: Material | None
    details: tuple[TrayDetail, ...] = ()

    @property
    def detail_kind(self) -> str:
        """What breaks the layout's symmetry: the first detail's kind, or "none"."""
        return self.details[0].kind if self.details else "none"

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) x, y of the tray with its details, tray frame."""
        lo, hi = -np.asarray(self.half_size, np.float64), np.asarray(self.half_size, np.float64)
        for d in self.details:
            lo = np.minimum(lo, np.subtract(d.center, d.half))
            hi = np.maximum(hi, np.add(d.center, d.half))
        return lo, hi

    @property
    def n_slots(self) -> int:
        return len(self.centers)

    def slot_pose(self, k: int) -> np.ndarray:
        """Slot frame in the tray frame: the centre of the slot floor."""
        return pose_xy_yaw(float(self.centers[k, 0]), float(self.centers[k, 1]), self.floor_z, 0.0)

    def symmetry_turns(self) -> list[float]:
        """The turns (radians, besides 0) about the tray centre that map its slot layout onto itself."""
        turns = [np.pi]
        square_slot = self.shape == "round" or abs(self.slot_half[0] - self.slot_half[1]) < 1e-6
        if square_slot and _same_points(self.centers @ _turn(np.pi / 2).T, self.centers):
            turns += [np.pi / 2, -np.pi / 2]
        return [t for t in turns if _same_points(self.centers @ _turn(t).T, self.centers)]

    def symmetric_slots(self, slot: int) -> list[int]:
        """The other slots the layout's symmetry turns (:meth:`symmetry_turns`) carry ``slot`` onto."""
        out: set[int] = set()
        for turn in self.symmetry_turns():
            moved = _turn(turn) @ self.centers[slot]
            distances = np.linalg.norm(self.centers - moved, axis=1)
            k = int(np.argmin(distances))
            if distances[k] < 1e-6 and k != slot:
                out.add(k)
        return sorted(out)

    def footprint_corners(self) -> np.ndarray:
        """The corners (4, 3) of the tray's outline with its details at its top, tray frame."""
        lo, hi = self.extent()
        return np.array([[x, y, self.top_z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])

    def in_slot(self, local: np.ndarray, k: int) -> np.ndarray:
        """Tray-frame points (N, 3) inside slot k's footprint (floor, walls, seat top)."""
        dx = local[:, 0] - self.centers[k, 0]
        dy = local[:, 1] - self.centers[k, 1]
        if self.shape == "round":
            inside = dx * dx + dy * dy <= (self.slot_half[0] + FOOTPRINT_EPS_M) ** 2
        else:
            inside = (np.abs(dx) <= self.slot_half[0] + FOOTPRINT_EPS_M) & (np.abs(dy) <= self.slot_half[1] + FOOTPRINT_EPS_M)
        return inside & (local[:, 2] <= self.top_z + FOOTPRINT_EPS_M)

    def primitives(self, pose: np.ndarray) -> list[Primitive]:
        hx, hy = self.half_size
        prims: list[Primitive] = [d.primitive(pose) for d in self.details]
        if self.kind == "cavity":
            depth = self.top_z - self.floor_z
            prims.append(Box(TRAY_ENTITY, self.material, pose=pose @ pose_xy_yaw(0, 0, self.base_thickness / 2, 0),
                             half=np.array([hx, hy, self.base_thickness / 2])))
            holes = np.concatenate([self.centers, np.broadcast_to(self.slot_half, self.centers.shape)], axis=1)
            rect = holes if self.shape == "rect" else np.zeros((0, 4))
            round_ = holes[:, :3] if self.shape == "round" else np.zeros((0, 3))
            prims.append(PerforatedSlab(TRAY_ENTITY, self.material, pose=pose @ pose_xy_yaw(0, 0, self.floor_z + depth / 2, 0),
                                        half=np.array([hx, hy, depth / 2]), rect_holes=rect, round_holes=round_))
            return prims
        seat_h = self.floor_z - (self.base_thickness if self.board else 0.0)
        if self.board:
            prims.append(Box(TRAY_ENTITY, self.material, pose=pose @ pose_xy_yaw(0, 0, self.base_thickness / 2, 0),
                             half=np.array([hx, hy, self.base_thickness / 2])))
        assert self.seat_material is not None
        for cx, cy in self.centers:
            seat_pose = pose @ pose_xy_yaw(float(cx), float(cy), self.floor_z - seat_h / 2, 0)
            if self.shape == "round":
                prims.append(Cylinder(TRAY_ENTITY, self.seat_material, pose=seat_pose, radius=float(self.slot_half[0]),
                                      half_height=seat_h / 2))
            else:
                prims.append(Box(TRAY_ENTITY, self.seat_material, pose=seat_pose,
                                 half=np.array([self.slot_half[0], self.slot_half[1], seat_h / 2])))
        return prims


def tray_material(rng: np.random.Generator) -> Material:
    """Moulded plastic (plain: no fixed grain, whose pattern no person could tell turned from unturned), painted
    or raw wood, or a printed board."""
    roll = rng.random()
    if roll < 0.6:
        return plain_material(rng, grain=0.0)
    if roll < 0.85:
        return textured_material(rng, ("wood",), 256, 0.0012)
    return textured_material(rng, ("noise", "paper", "pattern"), 256, 0.001)


def sample_tray(rng: np.random.Generator, object_half: np.ndarray, object_height: float, round_object: bool,
                kind: str | None = None) -> Tray:
    """A tray whose slots fit an object of footprint half sizes ``object_half`` (x, y) and ``object_height``;
    ``kind`` ("cavity" | "seats") or a random one."""
    drawn = "cavity" if rng.random() < 0.7 else "seats"
    kind = kind or drawn
    shape = "round" if round_object and rng.random() < 0.8 else "rect"
    clearance = float(rng.uniform(0.002, 0.008))
    if shape == "round":
        radius = float(max(object_half)) + clearance
        slot_half = np.array([radius, radius])
    else:
        slot_half = np.asarray(object_half, np.float64) + clearance
    max_slots = int(rng.integers(2, 13))
    rows = int(rng.integers(1, 4))
    cols = max(2, min(5, int(np.ceil(max_slots / rows))))
    if kind == "cavity":
        wall = float(rng.uniform(0.005, 0.015))
        border = float(rng.uniform(0.008, 0.02))
    else:
        wall = float(rng.uniform(0.01, 0.03))
        border = float(rng.uniform(0.01, 0.025))
    pitch = 2 * slot_half + wall
    xs = (np.arange(cols) - (cols - 1) / 2) * pitch[0]
    ys = (np.arange(rows) - (rows - 1) / 2) * pitch[1]
    centers = np.array([[x, y] for y in ys for x in xs])
    half_size = np.array([xs.max() + slot_half[0] + border, ys.max() + slot_half[1] + border])
    base = float(rng.uniform(0.004, 0.009))
    material = tray_material(rng)
    if kind == "cavity":
        depth = float(np.clip(rng.uniform(0.3, 0.8) * object_height, 0.008, 0.035))
        details = sample_details(rng, half_size, border, base + depth, material)
        return Tray(kind, shape, centers, slot_half, half_size, base, base + depth, base, True, material, None, details)
    board = bool(rng.random() < 0.7)
    seat_h = float(rng.uniform(0.0015, 0.004))
    floor = (base if board else 0.0) + seat_h
    seat_material = plain_material(rng, saturated=True)
    details = sample_details(rng, half_size, border, base, material) if board else ()
    return Tray(kind, shape, centers, slot_half, half_size, floor, floor, base, board, material, seat_material, details)


def _turn(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _same_points(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two (K, 2) point sets are the same set (within a micrometre)."""
    return bool(np.all(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2).min(axis=1) < 1e-6))


def sticker_material(rng: np.random.Generator) -> Material:
    """A printed label or a plain coloured sticker."""
    if rng.random() < 0.5:
        return textured_material(rng, ("pattern", "paper", "noise"), 64, 0.0006)
    return plain_material(rng, saturated=bool(rng.random() < 0.7))


def sample_details(rng: np.random.Generator, half_size: np.ndarray, border: float, surface_z: float,
                   material: Material) -> tuple[TrayDetail, ...]:
    """At the +x end of a tray whose rim or board top is at ``surface_z``: a sticker on the rim, a wider end
    carrying a label, a grip handle, or nothing (rates :data:`DETAIL_RATES`)."""
    roll, kind = float(rng.random()), "none"
    for name, rate in DETAIL_RATES:
        if roll < rate:
            kind = name
            break
        roll -= rate
    hx, hy = float(half_size[0]), float(half_size[1])
    across = float(rng.uniform(0.3, 0.7)) * hy
    sticker_z = (surface_z, surface_z + STICKER_THICKNESS_M)
    if kind == "sticker":
        return (TrayDetail(kind, (hx - 0.5 * border, 0.0), (0.4 * border, across), *sticker_z, sticker_material(rng)),)
    if kind == "label_end":
        width = float(rng.uniform(0.012, 0.025))
        end = TrayDetail(kind, (hx + 0.5 * width, 0.0), (0.5 * width, hy), 0.0, surface_z, material)
        label = TrayDetail(kind, (hx + 0.5 * width, 0.0), (0.4 * width, across), *sticker_z, sticker_material(rng))
        return end, label
    if kind == "handle":
        reach = float(rng.uniform(0.015, 0.03))
        return (TrayDetail(kind, (hx + 0.5 * reach, 0.0), (0.5 * reach, float(rng.uniform(0.3, 0.6)) * hy), 0.0, surface_z, material),)
    return ()
