"""The human demonstration video: hand-free still frames, a hand + arm that comes in from a frame edge,
grips the object, carries it along a lifted path into the demonstrated slot, lets go and leaves, then
hand-free still frames again.

The hand's path is a list of key points of the grip point (the top centre of the held object) joined
by smooth steps; while held, the object hangs from the grip point and turns from its start yaw to its
yaw in the slot. The arm points away from the camera (turned by up to 100 deg), so it comes in from a
frame edge. While the hand moves, each frame is shifted by up to ``JITTER_PX`` whole pixels (a hand-held
camera); the still frames are not, so the first and last frames are exact renders.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from datagen.scene3d.layout import SceneSpec, ViewLayout
from datagen.scene3d.objects import UP
from datagen.scene3d.primitives import Primitive
from datagen.scene3d.raycast import Frame, ViewRenderer
from datagen.scene3d.tray import pose_xy_yaw
from datagen.scene3d.views import object_primitive, static_primitives, view_renderer

# frames per phase: still, enter, descend, grip, carry, lower, release, leave, still
PHASES = (("still", 4), ("enter", 5), ("descend", 3), ("grip", 1), ("carry", 8), ("lower", 3), ("release", 1),
          ("leave", 4), ("still_end", 4))
STILL_PHASES = ("still", "still_end")
OPEN_FINGERS_M = 0.012
JITTER_PX = 1  # a hand-held camera shakes while the hand moves: whole-pixel shifts of those frames
HAND_CLEARANCE_PX = 40


@dataclass
class VideoFrame:
    index: int
    frame: Frame
    hand_present: bool
    phase: str


def _phase_at(index: int) -> tuple[str, float]:
    """The phase of frame ``index`` and how far into it (0 < s <= 1)."""
    start = 0
    for name, n in PHASES:
        if index < start + n:
            return name, (index - start + 1) / n
        start += n
    raise IndexError(index)


def shifted(frame: Frame, dx: int, dy: int) -> Frame:
    """The frame moved by whole pixels (edges repeated): RGB, depth, ids and points stay consistent."""
    if dx == 0 and dy == 0:
        return frame

    def move(a: np.ndarray) -> np.ndarray:
        pad = [(abs(dy), abs(dy)), (abs(dx), abs(dx))] + [(0, 0)] * (a.ndim - 2)
        padded = np.pad(a, pad, mode="edge")
        h, w = a.shape[:2]
        y0, x0 = abs(dy) - dy, abs(dx) - dx
        return padded[y0:y0 + h, x0:x0 + w]

    points = move(frame.points) if frame.points.ndim == 3 else frame.points
    return Frame(move(frame.rgb), move(frame.depth), move(frame.prim), frame.entities, points)


def _smooth(s: float) -> float:
    return s * s * (3.0 - 2.0 * s)


def _yaw(pose: np.ndarray) -> float:
    return float(np.arctan2(pose[1, 0], pose[0, 0]))


class HumanVideo:
    """Frame by frame render of the demonstration (``frames()``), and its timeline."""

    def __init__(self, spec: SceneSpec) -> None:
        self.spec = spec
        view = spec.human
        self.view: ViewLayout = view
        self.renderer: ViewRenderer = view_renderer(view.camera, static_primitives(spec, view), view.lighting)
        self.start_pose = view.object_pose
        self.end_pose = spec.placed_pose(view, spec.demo_slot)
        half = spec.obj.half[2]
        self.start_top = self.start_pose[:3, 3] + UP * half
        self.end_top = self.end_pose[:3, 3] + UP * half
        end_yaw = _yaw(self.end_pose)
        start_yaw = _yaw(self.start_pose)
        symmetry = np.pi if spec.obj.kind == "box" else 2 * np.pi  # a box looks the same turned by 180 deg
        self.turn = float((end_yaw - start_yaw + symmetry / 2) % symmetry - symmetry / 2)
        self.arm_dir = self._arm_direction()
        depth = spec.tray.top_z - spec.tray.floor_z
        self.finger_depth = float(np.clip(spec.obj.height - depth - 0.003, 0.004, 0.6 * spec.obj.height))
        self.out_start = self._outside(self.start_top)
        self.out_end = self._outside(self.end_top)

    @property
    def n_frames(self) -> int:
        return sum(n for _, n in PHASES)

    def phase_start(self, name: str) -> int:
        names = [phase for phase, _ in PHASES]
        return sum(n for _, n in PHASES[:names.index(name)])

    def _arm_direction(self) -> np.ndarray:
        """Horizontal unit vector from the scene toward the person: away from the camera, turned by up to 100 deg
        (an arm toward the camera would pass by its lens)."""
        away = self.start_top - self.view.camera.origin
        base = float(np.arctan2(away[1], away[0])) if np.hypot(away[0], away[1]) > 0.05 else 0.0
        rng = np.random.default_rng([self.spec.seed, 7])
        angle = base + float(rng.uniform(-np.deg2rad(100), np.deg2rad(100)))
        return np.array([np.cos(angle), np.sin(angle), 0.0])

    def _outside(self, top: np.ndarray) -> np.ndarray:
        """A grip point along the arm direction, high enough and far enough that the hand is out of the frame."""
        camera = self.view.camera
        for step in range(1, 80):
            point = top + self.arm_dir * 0.03 * step + UP * min(0.15, 0.015 * step)
            ring = point + np.array([[dx, dy, dz] for dx in (-0.06, 0.06) for dy in (-0.06, 0.06) for dz in (-0.04, 0.06)])
            pixels, z = camera.project(ring)
            inside = (pixels[:, 0] > -HAND_CLEARANCE_PX) & (pixels[:, 0] < camera.width + HAND_CLEARANCE_PX) & \
                     (pixels[:, 1] > -HAND_CLEARANCE_PX) & (pixels[:, 1] < camera.height + HAND_CLEARANCE_PX) & (z > 0)
            if not inside.any():
                return point
        return top + self.arm_dir * 2.4 + UP * 0.25

    def _grip_axis(self, object_pose: np.ndarray) -> tuple[np.ndarray, float]:
        """The object axis most across the arm, and the object's half width along it."""
        x_axis, y_axis = object_pose[:3, 0], object_pose[:3, 1]
        if self.spec.obj.kind == "cylinder":
            across = np.cross(UP, self.arm_dir)
            return across, float(self.spec.obj.half[0])
        if abs(x_axis @ self.arm_dir) < abs(y_axis @ self.arm_dir):
            return x_axis, float(self.spec.obj.half[0])
        return y_axis, float(self.spec.obj.half[1])

    def state(self, index: int) -> tuple[str, np.ndarray, np.ndarray | None, float]:
        """(phase, object pose, grip point or None when no hand, finger opening) at frame ``index``."""
        phase, s = _phase_at(index)
        lift = UP * 0.08
        if phase == "still":
            return phase, self.start_pose, None, OPEN_FINGERS_M
        if phase == "still_end":
            return phase, self.end_pose, None, OPEN_FINGERS_M
        if phase == "enter":
            return phase, self.start_pose, self.out_start + (self.start_top + lift - self.out_start) * _smooth(s), OPEN_FINGERS_M
        if phase == "descend":
            return phase, self.start_pose, self.start_top + lift * (1 - _smooth(s)), OPEN_FINGERS_M
        if phase == "grip":
            return phase, self.start_pose, self.start_top, 0.0
        if phase in ("carry", "lower"):
            if phase == "carry":
                u = _smooth(s)
                top = (1 - u) ** 2 * self.start_top + 2 * u * (1 - u) * ((self.start_top + self.end_top) / 2 + UP * 0.2) \
                    + u ** 2 * (self.end_top + lift)
                yaw = _yaw(self.start_pose) + self.turn * u
            else:
                top = self.end_top + lift * (1 - _smooth(s))
                yaw = _yaw(self.start_pose) + self.turn
            return phase, pose_xy_yaw(*(top - UP * self.spec.obj.half[2]), yaw), top, 0.0
        if phase == "release":
            return phase, self.end_pose, self.end_top, OPEN_FINGERS_M
        return phase, self.end_pose, self.end_top + lift + (self.out_end - self.end_top - lift) * _smooth(s), OPEN_FINGERS_M

    def dynamic(self, index: int) -> tuple[str, list[Primitive]]:
        phase, object_pose, grip, opening = self.state(index)
        prims: list[Primitive] = [object_primitive(self.spec, object_pose)]
        if grip is not None:
            axis, half_width = self._grip_axis(object_pose if phase not in ("enter", "descend") else self.start_pose)
            prims += self.spec.hand.primitives(grip, self.arm_dir, axis, half_width + opening, self.finger_depth)
        return phase, prims

    def jitter(self, index: int) -> tuple[int, int]:
        """The camera shake of frame ``index`` in whole pixels (0 in the still phases: the stills stay exact)."""
        phase, _ = _phase_at(index)
        if phase in STILL_PHASES:
            return 0, 0
        rng = np.random.default_rng([self.spec.seed, 11, index])
        dx, dy = rng.integers(-JITTER_PX, JITTER_PX + 1, 2)
        return int(dx), int(dy)

    def frames(self, with_points: tuple[int, ...] = (0,)) -> Iterator[VideoFrame]:
        """Every frame in order; the frames in ``with_points`` carry their world hit points."""
        still: dict[str, Frame] = {}  # nothing moves within a still phase: render it once
        for index in range(self.n_frames):
            phase, prims = self.dynamic(index)
            points = index in with_points
            frame = still.get(phase) if not points else None
            if frame is None:
                frame = self.renderer.frame(prims, with_points=points)
                if phase in STILL_PHASES:
                    still[phase] = frame
            dx, dy = self.jitter(index)
            yield VideoFrame(index, shifted(frame, dx, dy), len(prims) > 1, phase)
