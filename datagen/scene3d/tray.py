"""Trays with identical repeated slots, in the tray's own frame (origin at the centre of its footprint on
the table, z up).

* ``cavity``: a base slab plus a perforated slab on top (:class:`PerforatedSlab`): a grid of recessed
  rectangular or round cavities whose walls hide the lower part of a placed object;
* ``seats``: flat seats without a cavity, thin coaster-like squares or discs of another colour, on a
  board or straight on the table.

A slot is its footprint (rectangle or disc) at the height of its floor (cavity floor or seat top).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datagen.scene3d.materials import Material, plain_material, textured_material
from datagen.scene3d.primitives import Box, Cylinder, PerforatedSlab, Primitive

TRAY_ENTITY = "tray"
FOOTPRINT_EPS_M = 1e-6


def pose_xy_yaw(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.eye(4)
    out[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    out[:3, 3] = [x, y, z]
    return out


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

    @property
    def n_slots(self) -> int:
        return len(self.centers)

    def slot_pose(self, k: int) -> np.ndarray:
        """Slot frame in the tray frame: the centre of the slot floor."""
        return pose_xy_yaw(float(self.centers[k, 0]), float(self.centers[k, 1]), self.floor_z, 0.0)

    def footprint_corners(self) -> np.ndarray:
        """The tray's outline corners (4, 3) at its top, tray frame."""
        hx, hy = self.half_size
        return np.array([[sx * hx, sy * hy, self.top_z] for sx in (-1, 1) for sy in (-1, 1)])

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
        prims: list[Primitive] = []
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
    """Moulded plastic (plain), painted or raw wood, or a printed board."""
    roll = rng.random()
    if roll < 0.6:
        return plain_material(rng)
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
        return Tray(kind, shape, centers, slot_half, half_size, base, base + depth, base, True, material, None)
    board = bool(rng.random() < 0.7)
    seat_h = float(rng.uniform(0.0015, 0.004))
    floor = (base if board else 0.0) + seat_h
    seat_material = plain_material(rng, saturated=True)
    return Tray(kind, shape, centers, slot_half, half_size, floor, floor, base, board, material, seat_material)
