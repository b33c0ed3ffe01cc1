"""Scene sampling: what stands where on the table in the human video and in the robot view, the
cameras and the lighting of each view.

Between the two views the tray is moved and turned (:func:`tray_turn`: mostly a nudge, sometimes set
down anew, sometimes turned any way), the object rests at another table place and the distractors
move; the lighting and white balance change. :class:`Variation` says what else changes
(another robot viewpoint, another table, other slots occupied). World frame: z up, metres, table z = 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datagen.scene3d.camera import PinholeCamera, look_at
from datagen.scene3d.materials import Lighting, Material, random_lighting, textured_material
from datagen.scene3d.objects import HandModel, ObjectSpec, fitting_object, sample_hand, sample_object
from datagen.scene3d.tray import Tray, pose_xy_yaw, sample_tray

IMAGE_SIZE = (480, 640)  # (H, W)
TABLE_HALF_EXTENT_M = 1.6
# the table texture covers this around the scene's centre unrepeated (both axes): of the table pixels of the 96 views
# of tuning seed 22500's benchmark, 1.5 % lie beyond it on average, 13 % in the widest view
TABLE_TEXTURE_HALF_M = 0.8
CAMERA_DISTANCE_M = (0.4, 1.0)
CAMERA_TILT_DEG = (0.0, 50.0)  # off vertical
VIEW_MARGIN_PX = 12
SCENE_ATTEMPTS = 5
TABLE_KINDS = ("wood", "stone", "fabric", "noise", "paper", "pattern")
# how a person moves a tray between the demonstration and the robot's turn: (share, kind, degrees)
TRAY_TURNS = ((0.55, "nudge", 12.0), (0.25, "set_down", 90.0), (0.20, "any", 180.0))
NUDGE_LIMIT_DEG = 35.0


@dataclass(frozen=True)
class Variation:
    """What differs between the demonstration and the robot view beyond the tray / object / light moves."""

    new_viewpoint: bool
    new_table: bool
    new_occupancy: bool


@dataclass
class ViewLayout:
    tray_pose: np.ndarray  # tray frame -> world
    object_pose: np.ndarray  # the pick object's start (object centre -> world)
    distractors: list[tuple[ObjectSpec, np.ndarray]]
    occupied: list[int]  # slots holding an occupant
    table: Material
    lighting: Lighting
    camera: PinholeCamera
    camera_params: dict[str, float]


@dataclass
class SceneSpec:
    seed: int
    obj: ObjectSpec
    tray: Tray
    demo_slot: int
    object_in_slot: np.ndarray  # object centre in the slot frame (the demonstrated relative pose)
    occupants: list[ObjectSpec]  # one per slot (used where a slot is occupied)
    occupant_in_slot: list[np.ndarray]
    hand: HandModel
    human: ViewLayout
    robot: ViewLayout

    def placed_pose(self, view: ViewLayout, slot: int) -> np.ndarray:
        """The pick object in ``slot`` of the tray as it stands in ``view`` (world)."""
        return view.tray_pose @ self.tray.slot_pose(slot) @ self.object_in_slot

    def occupant_pose(self, view: ViewLayout, slot: int) -> np.ndarray:
        return view.tray_pose @ self.tray.slot_pose(slot) @ self.occupant_in_slot[slot]


def tray_turn(rng: np.random.Generator) -> float:
    """The tray's turn (radians) between the two views, drawn from :data:`TRAY_TURNS`: a nudge (normal,
    12 degrees, clipped at 35), set down anew (uniform within 90 degrees) or turned any way (uniform)."""
    roll = float(rng.random())
    kind, degrees = TRAY_TURNS[-1][1:]
    for share, name, limit in TRAY_TURNS:
        if roll < share:
            kind, degrees = name, limit
            break
        roll -= share
    if kind == "nudge":
        return float(np.deg2rad(np.clip(rng.normal(0.0, degrees), -NUDGE_LIMIT_DEG, NUDGE_LIMIT_DEG)))
    return float(np.deg2rad(rng.uniform(-degrees, degrees)))


def _table_poses(rng: np.random.Generator, tray: Tray, radii: list[float], yaw: float) -> tuple[np.ndarray, list[np.ndarray]] | None:
    """A tray pose turned by ``yaw`` and a table place (x, y) for each radius, keeping footprints apart; None on failure."""
    tray_pose = pose_xy_yaw(float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.05, 0.05)), 0.0, yaw)
    tray_radius = float(np.linalg.norm(tray.footprint_corners()[:, :2], axis=1).max())
    taken: list[tuple[np.ndarray, float]] = [(tray_pose[:2, 3], tray_radius)]
    places = []
    for k, radius in enumerate(radii):
        for _ in range(200):
            reach = tray_radius + radius + (rng.uniform(0.015, 0.09) if k == 0 else rng.uniform(0.01, 0.2))
            angle = rng.uniform(-np.pi, np.pi)
            xy = tray_pose[:2, 3] + reach * np.array([np.cos(angle), np.sin(angle)])
            if all(np.linalg.norm(xy - c) > radius + r + 0.008 for c, r in taken):
                break
        else:
            return None
        taken.append((xy, radius))
        places.append(xy)
    return tray_pose, places


def _intrinsics(rng: np.random.Generator, image_size: tuple[int, int]) -> tuple[float, float, float, float]:
    """Focal 500-640 px at 640 px wide (scaled to the width), principal point near the centre."""
    h, w = image_size
    scale = w / 640.0
    f = float(rng.uniform(500.0, 640.0)) * scale
    return (f, f * float(rng.uniform(0.995, 1.005)), w / 2 + float(rng.uniform(-8, 8)) * scale,
            h / 2 + float(rng.uniform(-6, 6)) * scale)


def sample_camera(rng: np.random.Generator, needed: np.ndarray, base: dict[str, float] | None,
                  new_viewpoint: bool, image_size: tuple[int, int]) -> tuple[PinholeCamera, dict[str, float]]:
    """A camera seeing every ``needed`` point: any azimuth, tilt up to 50 deg off vertical, 0.4-1.0 m.
    With ``base`` (the human camera) and no new viewpoint, the robot camera stays near it."""
    target = needed.mean(axis=0)
    h, w = image_size
    for _ in range(80):
        if base is None or new_viewpoint:
            turn = float(rng.choice([-1, 1]) * rng.uniform(40, 180))
            azimuth = float(rng.uniform(0, 360)) if base is None else base["azimuth_deg"] + turn
            tilt = float(rng.uniform(*CAMERA_TILT_DEG))
            distance = float(rng.uniform(*CAMERA_DISTANCE_M))
        else:
            azimuth = base["azimuth_deg"] + float(rng.uniform(-15, 15))
            tilt = float(np.clip(base["tilt_deg"] + rng.uniform(-8, 8), *CAMERA_TILT_DEG))
            distance = float(np.clip(base["distance_m"] * rng.uniform(0.9, 1.1), *CAMERA_DISTANCE_M))
        aim = target + np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), 0.0])
        fx, fy, cx, cy = _intrinsics(rng, image_size)
        roll = float(np.deg2rad(rng.uniform(-8, 8)))
        while distance <= CAMERA_DISTANCE_M[1] + 1e-9:
            az, tl = np.deg2rad(azimuth), np.deg2rad(max(tilt, 0.5))
            position = aim + distance * np.array([np.sin(tl) * np.cos(az), np.sin(tl) * np.sin(az), np.cos(tl)])
            camera = PinholeCamera(fx, fy, cx, cy, w, h, look_at(position, aim, roll))
            if camera.in_view(needed, VIEW_MARGIN_PX * w / 640.0):
                return camera, {"azimuth_deg": azimuth % 360, "tilt_deg": tilt, "distance_m": distance}
            distance += 0.04
    raise RuntimeError("no camera pose keeps the tray and the objects in view")


def needed_points(spec_tray: Tray, tray_pose: np.ndarray, objects: list[tuple[ObjectSpec, np.ndarray]]) -> np.ndarray:
    """World points a view must see: the tray outline at its top and the bounding corners of each object."""
    points = [(tray_pose @ np.c_[spec_tray.footprint_corners(), np.ones(4)].T).T[:, :3]]
    for obj, pose in objects:
        r = obj.radius_xy
        corners = np.array([[sx * r, sy * r, sz * obj.half[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        points.append(corners + pose[:3, 3])
    return np.concatenate(points)


def sample_view(rng: np.random.Generator, spec_tray: Tray, obj: ObjectSpec, distractors: list[ObjectSpec], occupied: list[int],
                table: Material, lighting: Lighting, base: dict[str, float] | None, new_viewpoint: bool,
                image_size: tuple[int, int], tray_yaw: float) -> ViewLayout:
    for _ in range(50):
        placed = _table_poses(rng, spec_tray, [obj.radius_xy] + [d.radius_xy for d in distractors], tray_yaw)
        if placed is not None:
            break
    else:
        raise RuntimeError("no table layout keeps the objects apart")
    tray_pose, places = placed
    object_pose = pose_xy_yaw(places[0][0], places[0][1], obj.half[2], float(rng.uniform(-np.pi, np.pi)))
    distractor_poses = [(d, pose_xy_yaw(xy[0], xy[1], d.half[2], float(rng.uniform(-np.pi, np.pi))))
                        for d, xy in zip(distractors, places[1:], strict=True)]
    needed = needed_points(spec_tray, tray_pose, [(obj, object_pose)])
    camera, params = sample_camera(rng, needed, base, new_viewpoint, image_size)
    return ViewLayout(tray_pose, object_pose, distractor_poses, occupied, table, lighting, camera, params)


def table_material(rng: np.random.Generator) -> Material:
    """A table texture of 1.5-4 mm texels covering TABLE_TEXTURE_HALF_M around the scene's centre (the texture
    coordinates are the world x, y) without repeating. A texture repeated mirrored in both directions is symmetric
    under a half turn about each corner where two folds meet: with 512 texels (0.8-2 m) folds crossed the tabletop
    the cameras see, and the camera motion matched on the table came out turned by 180 degrees."""
    texel = float(rng.uniform(0.0015, 0.004))
    side = int(np.ceil(2 * TABLE_TEXTURE_HALF_M / texel))
    material = textured_material(rng, TABLE_KINDS, side, texel)
    material.origin_m = -TABLE_TEXTURE_HALF_M
    return material


def sample_scene(seed: int, variation: Variation, image_size: tuple[int, int] = IMAGE_SIZE,
                 tray_kind: str | None = None) -> SceneSpec:
    """Everything of one scene, drawn from ``seed`` alone; ``tray_kind`` ("cavity" | "seats") fixes the tray kind.
    A draw whose layout or cameras do not fit is drawn again from the same stream (still deterministic)."""
    rng = np.random.default_rng(seed)
    for _ in range(SCENE_ATTEMPTS - 1):
        try:
            return _draw_scene(rng, seed, variation, image_size, tray_kind)
        except RuntimeError:
            continue
    return _draw_scene(rng, seed, variation, image_size, tray_kind)


def _draw_scene(rng: np.random.Generator, seed: int, variation: Variation, image_size: tuple[int, int],
                tray_kind: str | None) -> SceneSpec:
    obj = sample_object(rng)
    tray = sample_tray(rng, obj.half[:2], obj.height, obj.kind == "cylinder", tray_kind)
    demo_slot = int(rng.integers(0, tray.n_slots))
    room = tray.slot_half - (obj.half[:2] if tray.shape == "rect" else np.array([obj.half[0]] * 2))
    offset = rng.uniform(-0.5, 0.5, 2) * np.maximum(room, 0.0)
    object_in_slot = pose_xy_yaw(float(offset[0]), float(offset[1]), float(obj.half[2]), 0.0)
    occupants = [fitting_object(rng, tray.slot_half, tray.shape == "round") for _ in range(tray.n_slots)]
    occupant_in_slot = [pose_xy_yaw(0.0, 0.0, float(o.half[2]), float(rng.uniform(-0.05, 0.05)) if o.kind == "box" else 0.0)
                        for o in occupants]
    free = [k for k in range(tray.n_slots) if k != demo_slot]
    n_human = int(rng.integers(0, len(free) // 2 + 1))
    human_occupied = sorted(int(k) for k in rng.choice(free, size=n_human, replace=False)) if n_human else []
    robot_occupied = list(human_occupied)
    if variation.new_occupancy and len(free) >= 2:
        while robot_occupied == human_occupied:
            n_robot = int(rng.integers(1, len(free)))
            robot_occupied = sorted(int(k) for k in rng.choice(free, size=n_robot, replace=False))
    distractors = [sample_object(rng, scale=float(rng.uniform(0.8, 1.4))) for _ in range(int(rng.integers(1, 5)))]
    human_table = table_material(rng)
    robot_table = table_material(rng) if variation.new_table else human_table
    human_light = random_lighting(rng, float(rng.uniform(-0.3, 0.3)), float(rng.uniform(0.9, 1.15)))
    change = 0.5 if variation.new_table else 0.15
    robot_light = random_lighting(rng, float(rng.uniform(-change, change)), float(rng.uniform(1 - change, 1 + change)))
    human_yaw = float(rng.uniform(-np.pi, np.pi))
    human = sample_view(rng, tray, obj, distractors, human_occupied, human_table, human_light, None, False, image_size, human_yaw)
    robot = sample_view(rng, tray, obj, distractors, robot_occupied, robot_table, robot_light, human.camera_params,
                        variation.new_viewpoint, image_size, human_yaw + tray_turn(rng))
    return SceneSpec(seed, obj, tray, demo_slot, object_in_slot, occupants, occupant_in_slot, sample_hand(rng), human, robot)
