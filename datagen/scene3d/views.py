"""The primitives of one view and its exact masks.

Entities: ``table``, ``tray`` (slabs, board and seats), ``object`` (the pick object), ``occupant<k>``
(what fills slot k), ``distractor<i>``, ``hand``. A slot's mask is every visible tray pixel whose
point lies inside the slot's footprint (the cavity floor and inner walls, or the seat top): exact,
from the z-buffer's hit points.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datagen.scene3d.camera import PinholeCamera
from datagen.scene3d.layout import TABLE_HALF_EXTENT_M, SceneSpec, ViewLayout
from datagen.scene3d.materials import Lighting, perturbed_lighting
from datagen.scene3d.primitives import Primitive, TablePlane
from datagen.scene3d.raycast import Frame, ViewRenderer, cast
from datagen.scene3d.tray import TRAY_ENTITY

OBJECT_ENTITY = "object"
MIN_VISIBLE_SLOT_FRACTION = 0.5
MIN_SLOT_PIXELS = 30


def static_primitives(spec: SceneSpec, view: ViewLayout) -> list[Primitive]:
    """Table, tray, occupants of the occupied slots, distractors (everything that stays put in a view)."""
    prims: list[Primitive] = [TablePlane("table", view.table, half_extent=TABLE_HALF_EXTENT_M)]
    prims += spec.tray.primitives(view.tray_pose)
    for slot in view.occupied:
        prims.append(spec.occupants[slot].primitive(f"occupant{slot}", spec.occupant_pose(view, slot)))
    for index, (obj, pose) in enumerate(view.distractors):
        prims.append(obj.primitive(f"distractor{index}", pose))
    return prims


def object_primitive(spec: SceneSpec, pose: np.ndarray) -> Primitive:
    return spec.obj.primitive(OBJECT_ENTITY, pose)


def view_renderer(camera: PinholeCamera, static: list[Primitive], lighting: Lighting) -> ViewRenderer:
    """A renderer whose shadow map is centred below the camera's line of sight."""
    forward = camera.camera_to_world[:3, 2]
    t = -camera.origin[2] / forward[2] if forward[2] < -1e-6 else 0.5
    center = camera.origin + t * forward
    center[2] = 0.0
    return ViewRenderer(camera, static, lighting, center)


def slot_mask(spec: SceneSpec, view: ViewLayout, frame: Frame, slot: int) -> np.ndarray:
    """Visible pixels of ``slot`` (of the tray as it stands in ``view``) in ``frame``."""
    tray = frame.mask(TRAY_ENTITY)
    points = frame.points[tray]
    rotation, origin = view.tray_pose[:3, :3], view.tray_pose[:3, 3]
    inside = spec.tray.in_slot((points - origin) @ rotation, slot)
    mask = np.zeros(tray.shape, bool)
    mask[tray] = inside
    return mask


def tray_only(spec: SceneSpec, view: ViewLayout) -> Frame:
    """The tray alone (nothing else occludes it), for the visible fraction of each slot."""
    prims = spec.tray.primitives(view.tray_pose)
    hits = cast(view.camera, prims)
    camera = view.camera
    points = camera.origin + np.where(np.isfinite(hits.t), hits.t, 0.0)[..., None] * camera.directions
    return Frame(np.zeros((*camera.shape, 3), np.float32), np.where(hits.prim >= 0, hits.t, 0.0), hits.prim,
                 [p.entity for p in prims], points)


@dataclass
class RobotViews:
    """The robot view with the object at its start (``start``), the masks of the empty slots that the robot
    sees (the demonstrated slot first), the object placed in each of them (``placed_masks``), and the
    full render with the object in the demonstrated slot (``end``)."""

    start: Frame
    end: Frame
    slots: list[int]
    slot_masks: list[np.ndarray]
    placed_masks: list[np.ndarray]
    renderer: ViewRenderer


def robot_views(spec: SceneSpec) -> RobotViews:
    view = spec.robot
    renderer = view_renderer(view.camera, static_primitives(spec, view), view.lighting)
    start = renderer.frame([object_primitive(spec, view.object_pose)])
    alone = tray_only(spec, view)
    candidates = [spec.demo_slot] + [k for k in range(spec.tray.n_slots) if k != spec.demo_slot and k not in view.occupied]
    end = renderer.frame([object_primitive(spec, spec.placed_pose(view, spec.demo_slot))], with_points=False)
    slots, slot_masks, placed_masks = [], [], []
    for slot in candidates:
        mask = slot_mask(spec, view, start, slot)
        if slot != spec.demo_slot:
            unoccluded = int(slot_mask(spec, view, alone, slot).sum())
            if unoccluded < MIN_SLOT_PIXELS or mask.sum() < MIN_VISIBLE_SLOT_FRACTION * unoccluded:
                continue  # mostly hidden: not an empty slot the robot can see
            placed = renderer.frame([object_primitive(spec, spec.placed_pose(view, slot))], shade=False, with_points=False)
        else:
            placed = end  # the demonstrated slot's placed frame is the robot-side end frame
        slots.append(slot)
        slot_masks.append(mask)
        placed_masks.append(placed.mask(OBJECT_ENTITY))
    return RobotViews(start, end, slots, slot_masks, placed_masks, renderer)


def camera_motion(spec: SceneSpec, slot: int) -> np.ndarray:
    """The gt transform in the robot camera frame: object from its robot-view start into ``slot``."""
    view = spec.robot
    world_to_robot = view.camera.world_to_camera
    return world_to_robot @ spec.placed_pose(view, slot) @ np.linalg.inv(view.object_pose) @ view.camera.camera_to_world


@dataclass
class DemonstrationPair:
    """Two stills of the human view: ``start`` (the slot empty, the object at its table place) and ``end``
    (the object in the demonstrated slot), the camera nudged and the light changed between them;
    ``slot_mask`` on start, ``object_mask`` on end."""

    start: Frame
    end: Frame
    slot_mask: np.ndarray
    object_mask: np.ndarray


def nudged_camera(camera: PinholeCamera, rng: np.random.Generator, turn_deg: float, shift_m: float) -> PinholeCamera:
    """The camera turned by up to ``turn_deg`` about a random axis and moved by up to ``shift_m`` (a hand-held camera)."""
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    angle = np.deg2rad(rng.uniform(-turn_deg, turn_deg))
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    rotation = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)
    pose = camera.camera_to_world.copy()
    pose[:3, :3] = rotation @ pose[:3, :3]
    pose[:3, 3] += rng.uniform(-shift_m, shift_m, 3)
    return PinholeCamera(camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height, pose)


def demonstration_pair(spec: SceneSpec, rng: np.random.Generator, turn_deg: float, shift_m: float) -> DemonstrationPair:
    view = spec.human
    static = static_primitives(spec, view)
    end = view_renderer(view.camera, static, view.lighting).frame(
        [object_primitive(spec, spec.placed_pose(view, spec.demo_slot))], with_points=False)
    camera = nudged_camera(view.camera, rng, turn_deg, shift_m)
    light = perturbed_lighting(rng, view.lighting, 15.0, 0.12, 0.15)
    start = view_renderer(camera, static, light).frame([object_primitive(spec, view.object_pose)])
    return DemonstrationPair(start, end, slot_mask(spec, view, start, spec.demo_slot), end.mask(OBJECT_ENTITY))
