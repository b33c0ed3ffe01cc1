"""Generator 2's hard cases: what makes a photographic pair hard for Slot-Net, one kind per sample.

Kinds (``HARD_CASES``), given to each style's samples in turn, so that any 14 samples hold every kind:

* ``beside_tray``  - video: in start the pick object lies on the table right next to the placement object;
* ``on_tray``      - video: in start it lies on the placement object's top, between the slots;
* ``other_slot``   - video: in start it sits in another (empty) slot of the same placement object;
* ``low_contrast`` - the pick object is of the material of the slot's floor, lit like it; in video it
  also starts on a table of that material: little of the change is above a few grey levels;
* ``perspective``  - the camera is 38-52 degrees off top-down;
* ``camera``       - a real camera between the two shots: exposure and white balance re-metered,
  stronger noise, low JPEG quality, a shake of up to 1.5 px;
* ``shadow``       - a soft shadow (a hand or an arm out of view) falls over part of one frame only.

Every other draw of the sample is generator 2's ordinary randomisation (see ``compose``); in the
video style it includes the object starting beside the tray (``beside_tray_probability``) where
there is room in view, and a table of the placement object's own material (a white tray on a
white table: the slots' outlines barely show).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from benchmarks.devset.effects import Shot
from benchmarks.devset.scene import Camera, affine, ellipse, transform

HARD_CASES: dict[str, tuple[str, ...]] = {
    "removal": ("low_contrast", "perspective", "camera", "shadow"),
    "video": ("beside_tray", "on_tray", "other_slot", "low_contrast", "perspective", "camera", "shadow"),
}


@dataclass
class HardConfig:
    """Generator 2's hard-case knobs (the kinds are described in :mod:`benchmarks.devset.hardcases`)."""

    perspective_tilt: tuple[float, float] = (36.0, 48.0)
    beside_tray_fill: tuple[float, float] = (0.1, 0.3)
    beside_tray_probability: float = 0.8                   # other video kinds: the object starts beside the tray
    beside_tray_gap: tuple[float, float] = (0.05, 0.6)     # table units (a slot is 4-9 wide)
    table_texture_probability: float = 0.5                 # else the table is a photograph (a busy scene)
    tray_like_table_probability: float = 0.3               # the table of the placement object's own material
    low_contrast_gain: tuple[float, float] = (0.9, 1.08)  # the object's material against the slot floor's
    camera_gain_sigma: float = 0.1
    camera_wb_sigma: float = 0.05
    camera_jpeg: tuple[int, int] = (45, 80)
    camera_shake_px: float = 1.5
    camera_relight: float = 0.1
    camera_noise: float = 2.0                              # read noise x this


def hard_case(style: str, index: int) -> str:
    """The hard-case kind of sample ``index`` (samples alternate styles, so each style cycles its own list)."""
    kinds = HARD_CASES[style]
    return kinds[(index // 2) % len(kinds)]


def all_kinds() -> tuple[str, ...]:
    return tuple(dict.fromkeys(k for kinds in HARD_CASES.values() for k in kinds))


def _inside(polygon: np.ndarray, points: np.ndarray, margin: float) -> bool:
    c = polygon.astype(np.float32).reshape(-1, 1, 2)
    return all(cv2.pointPolygonTest(c, (float(x), float(y)), True) >= margin for x, y in points)


def _outside(polygon: np.ndarray, points: np.ndarray, margin: float) -> bool:
    c = polygon.astype(np.float32).reshape(-1, 1, 2)
    return all(cv2.pointPolygonTest(c, (float(x), float(y)), True) <= -margin for x, y in points)


def _in_view(camera: Camera, points: np.ndarray, z: float, margin: float) -> bool:
    px = camera.project(points, z)
    return bool(np.all(px >= margin) and np.all(px <= camera.size - margin))


def beside_tray_spot(rng: np.random.Generator, camera: Camera, outline: np.ndarray, local: np.ndarray,
                     avoid: list[np.ndarray], gap_range: tuple[float, float], tries: int = 80) -> np.ndarray | None:
    """A footprint (``local`` posed) on the table within a small gap of the placement ``outline``, in view."""
    centre = outline.mean(axis=0)
    radius = float(np.linalg.norm(local, axis=1).max())
    for _ in range(tries):
        vertex = outline[int(rng.integers(len(outline)))]
        away = vertex - centre
        away /= max(float(np.linalg.norm(away)), 1e-9)
        gap = float(rng.uniform(*gap_range))
        foot = transform(local, affine(float(rng.uniform(0, 2 * math.pi)))) + vertex + away * (radius + gap)
        if not _outside(outline, foot, 0.1) or not _in_view(camera, foot, 0.0, camera.size * 0.03):
            continue
        if all(_outside(poly, foot, 0.3) for poly in avoid[1:]):
            return foot
    return None


def on_tray_spot(rng: np.random.Generator, outline: np.ndarray, target_hole: np.ndarray, local: np.ndarray,
                 tries: int = 60) -> np.ndarray | None:
    """A footprint on the placement object's top: inside its outline, clear of the target slot."""
    centre = outline.mean(axis=0)
    span = outline.max(axis=0) - outline.min(axis=0)
    for _ in range(tries):
        foot = transform(local, affine(float(rng.uniform(0, 2 * math.pi)))) + centre + rng.uniform(-0.4, 0.4, 2) * span
        if _inside(outline, foot, 0.0) and _outside(target_hole, foot, 0.3):
            return foot
    return None


def shadow_field(rng: np.random.Generator, n: int) -> tuple[np.ndarray, dict[str, float]]:
    """(n, n) float32 light factor in (0, 1]: an arm's soft shadow reaching in from one frame edge."""
    side = int(rng.integers(4))
    along = float(rng.uniform(0.2, 0.8)) * n
    reach = float(rng.uniform(0.3, 0.65)) * n
    width = float(rng.uniform(0.1, 0.22)) * n
    tip = {0: (along, reach), 1: (n - reach, along), 2: (along, n - reach), 3: (reach, along)}[side]
    root = {0: (along + rng.uniform(-0.2, 0.2) * n, -0.1 * n), 1: (1.1 * n, along + rng.uniform(-0.2, 0.2) * n),
            2: (along + rng.uniform(-0.2, 0.2) * n, 1.1 * n), 3: (-0.1 * n, along + rng.uniform(-0.2, 0.2) * n)}[side]
    cover = np.zeros((n, n), np.float32)
    cv2.line(cover, (int(root[0]), int(root[1])), (int(tip[0]), int(tip[1])), 1.0, int(width))
    hand = ellipse(width * 0.75, width * 0.55, 24) + np.array(tip)
    cv2.fillPoly(cover, [np.round(hand).astype(np.int32)], 1.0)
    sigma = float(rng.uniform(0.03, 0.08)) * n
    strength = float(rng.uniform(0.15, 0.35))  # ambient light fills an arm's shadow
    cover = cv2.GaussianBlur(cover, (0, 0), sigma)
    return (1.0 - strength * cover).astype(np.float32), {"strength": round(strength, 4), "side": side}


def camera_shots(rng: np.random.Generator, hard: HardConfig) -> list[Shot]:
    """The ``camera`` hard case: each shot re-metered, noisier, more compressed, shaken."""
    shots = [Shot.sample(rng, hard.camera_gain_sigma, hard.camera_wb_sigma, hard.camera_jpeg, hard.camera_shake_px,
                         hard.camera_relight) for _ in range(2)]
    for shot in shots:
        shot.read_noise *= hard.camera_noise
    return shots
