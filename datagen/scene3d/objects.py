"""Pick objects and distractors (boxes and upright cylinders of a few centimetres), and the hand + arm
that carries the object in the human video (skin-coloured capsules, a sleeve on the upper arm)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datagen.scene3d.materials import Material, plain_material, skin_material, textured_material
from datagen.scene3d.primitives import Box, Capsule, Cylinder, Primitive

HAND_ENTITY = "hand"
UP = np.array([0.0, 0.0, 1.0])
ARM_PIECES = 3


@dataclass
class ObjectSpec:
    kind: str  # "box" | "cylinder"
    half: np.ndarray  # (3,) half extents in its own frame (a cylinder: (r, r, h / 2))
    material: Material
    textured: bool

    @property
    def height(self) -> float:
        return float(2 * self.half[2])

    @property
    def radius_xy(self) -> float:
        """The radius of its footprint's circumscribed circle (for keeping objects apart)."""
        return float(np.hypot(self.half[0], self.half[1])) if self.kind == "box" else float(self.half[0])

    def primitive(self, entity: str, pose: np.ndarray) -> Primitive:
        """The solid with its centre at ``pose`` (object frame -> world)."""
        if self.kind == "cylinder":
            return Cylinder(entity, self.material, pose=pose, radius=float(self.half[0]), half_height=float(self.half[2]))
        return Box(entity, self.material, pose=pose, half=self.half.copy())

    def metadata(self) -> dict[str, object]:
        return {"kind": self.kind, "size_m": [round(float(2 * v), 6) for v in self.half], "textured": self.textured}


def object_material(rng: np.random.Generator, textured: bool) -> Material:
    """Textured: a printed / patterned surface. Weakly textured: a near uniform colour, no marks."""
    if textured:
        return textured_material(rng, ("print", "pattern", "paper", "noise", "wood"), 192, 0.0004)
    return plain_material(rng)


def sample_object(rng: np.random.Generator, textured: bool | None = None, kind: str | None = None,
                  scale: float = 1.0) -> ObjectSpec:
    kind = kind or ("box" if rng.random() < 0.65 else "cylinder")
    textured = bool(rng.random() < 0.5) if textured is None else textured
    if kind == "box":
        half = np.array([rng.uniform(0.015, 0.035), rng.uniform(0.015, 0.035), rng.uniform(0.0125, 0.035)]) * scale
    else:
        r = rng.uniform(0.014, 0.032) * scale
        half = np.array([r, r, rng.uniform(0.015, 0.04) * scale])
    return ObjectSpec(kind, half, object_material(rng, textured), textured)


def fitting_object(rng: np.random.Generator, slot_half: np.ndarray, round_slot: bool) -> ObjectSpec:
    """Another object that fits a slot (an occupant): a smaller footprint, any height."""
    room = float(min(slot_half)) - 0.002
    if round_slot or rng.random() < 0.4:
        r = rng.uniform(0.6, 1.0) * room
        half = np.array([r, r, rng.uniform(0.012, 0.035)])
        return ObjectSpec("cylinder", half, object_material(rng, bool(rng.random() < 0.5)), False)
    half = np.array([rng.uniform(0.6, 1.0) * (slot_half[0] - 0.002), rng.uniform(0.6, 1.0) * (slot_half[1] - 0.002),
                     rng.uniform(0.012, 0.035)])
    textured = bool(rng.random() < 0.5)
    return ObjectSpec("box", half, object_material(rng, textured), textured)


@dataclass
class HandModel:
    skin: Material
    sleeve: Material
    palm_radius: float
    finger_radius: float
    forearm_radius: float

    def primitives(self, grip_top: np.ndarray, arm_dir: np.ndarray, grip_axis: np.ndarray, half_width: float,
                   finger_depth: float) -> list[Primitive]:
        """Capsules of a hand gripping at ``grip_top`` (the top centre of what it holds) with fingers at
        ``half_width`` on either side along ``grip_axis`` reaching ``finger_depth`` down; the arm goes up
        and away along ``arm_dir`` (horizontal unit vector)."""
        pr, fr = self.palm_radius, self.finger_radius
        palm = grip_top + UP * (pr + 0.006)
        prims: list[Primitive] = [Capsule(HAND_ENTITY, self.skin, start=palm - arm_dir * 0.03, end=palm + arm_dir * 0.025, radius=pr)]
        spread = np.cross(UP, grip_axis)
        for side, offsets in ((1.0, (-0.011, 0.011)), (-1.0, (0.0,))):
            for offset in offsets:
                root = palm + grip_axis * side * (half_width + fr) * 0.8 + spread * offset
                tip = grip_top + grip_axis * side * (half_width + fr) + spread * offset - UP * finger_depth
                prims.append(Capsule(HAND_ENTITY, self.skin, start=root, end=tip, radius=fr))
        wrist = palm + arm_dir * 0.05 + UP * 0.012
        elbow = wrist + arm_dir * 0.25 + UP * 0.09
        shoulder = elbow + arm_dir * 0.28 + UP * 0.2
        prims += _chain(self.skin, wrist, elbow, self.forearm_radius, ARM_PIECES)
        prims += _chain(self.sleeve, elbow, shoulder, self.forearm_radius * 1.35, ARM_PIECES)
        return prims


def _chain(material: Material, start: np.ndarray, end: np.ndarray, radius: float, pieces: int) -> list[Primitive]:
    """One capsule as ``pieces`` shorter ones (the same solid): each piece culls to a smaller rectangle."""
    knots = [start + (end - start) * k / pieces for k in range(pieces + 1)]
    return [Capsule(HAND_ENTITY, material, start=a, end=b, radius=radius) for a, b in zip(knots[:-1], knots[1:], strict=True)]


def sample_hand(rng: np.random.Generator) -> HandModel:
    return HandModel(skin_material(rng), plain_material(rng), float(rng.uniform(0.019, 0.024)),
                     float(rng.uniform(0.0075, 0.0095)), float(rng.uniform(0.026, 0.032)))
