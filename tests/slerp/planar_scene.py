"""Planar RGB-D scenes for the homography-based classical backends (SIFT re-identification, NCC slots).

The project's first ``slerp benchmark``: a tray and a pick object as textured planes parallel to the
table, the tray fixed between the views, bold printed marks on every surface. The benchmark itself
now writes 3-D ray-cast scenes (:mod:`datagen.scene3d`); these planar scenes stay as the fixture of the
tests whose backends assume one plane-to-plane homography.

* the table: a plane z = 0 with a procedural table-top texture;
* the tray: the procedural renderer's grid tray (all slots empty) as a plane z = ``TRAY_HEIGHT_M``;
* the pick object: the renderer's sprite as a plane parallel to the table, beside the tray at the
  start, in its slot once placed; other slots hold copies of the other pick sprites.

Each layer is warped into the camera by its plane homography and composited back to front; depth is
the exact ray-plane distance of the front layer (uint16 mm). Ground truth:
``transforms[i] = W_R · A_place_i · A_start^-1 · W_R^-1``, masks from the visible layers.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from slerp.geometry import Intrinsics, invert_transform, make_transform, rotation_z
from slotnet.errors import UserError
from slotnet.fsutil import atomic_write_bytes
from slotnet.imageio import write_image

SETTINGS = ("view", "background", "occupancy")
TASKS = ("choclate in organier", "bottle in organizer", "coin in organizer", "cylinder in organizer", "egg in tray",
         "can in box", "candle in organizer", "bead in bead organizer")
IMAGE_SIZE = (480, 640)  # (H, W) of every camera
TEXTURE_SIDE = 560  # px, long side of the tray texture
TRAY_HEIGHT_M = 0.03
OBJECT_REST_M = 0.025  # the object's top face above the table when it lies beside the tray
OBJECT_RISE_M = 0.012  # ... above the tray plane once in a slot
TABLE_SIDE_M = 1.4
SURFACES = ("wood table", "marble counter", "stone table", "cloth tablecloth", "checkered tablecloth", "plain white table")


@dataclass
class Layer:
    """A textured plane: premultiplied colour (h, w, 3) float32, alpha (h, w), pose (local -> world 4x4),
    ``tex_to_local`` (3x3: texture (u, v, 1) -> local plane (x, y, 1) metres)."""

    name: str
    color: np.ndarray
    alpha: np.ndarray
    pose: np.ndarray
    tex_to_local: np.ndarray


@dataclass
class Camera:
    intrinsics: Intrinsics
    world_to_camera: np.ndarray  # 4x4
    shape: tuple[int, int]


def texture_frame(width: int, height: int, metres_per_px: float, cu: float | None = None, cv: float | None = None) -> np.ndarray:
    """Texture px -> local plane metres, centred on (cu, cv) (default the texture centre); v grows down, y up."""
    cu = width / 2.0 if cu is None else cu
    cv = height / 2.0 if cv is None else cv
    return np.array([[metres_per_px, 0.0, -cu * metres_per_px], [0.0, -metres_per_px, cv * metres_per_px], [0.0, 0.0, 1.0]])


def look_at(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """World -> camera 4x4 for a camera at ``position`` looking at ``target`` (OpenCV axes, world z up)."""
    forward = target - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.stack([right, down, forward])
    return make_transform(rotation, -rotation @ position)


def render(camera: Camera, layers: list[Layer], background: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Composite ``layers`` (back to front) -> (RGB float32 (H, W, 3) in [0, 1], depth metres (H, W),
    front layer index (H, W) int, -1 = none)."""
    h, w = camera.shape
    K = camera.intrinsics.matrix
    color = np.full((h, w, 3), background, np.float32)
    depth = np.zeros((h, w), np.float64)
    front = np.full((h, w), -1, np.int64)
    rays = np.linalg.inv(K) @ np.stack([*np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)),
                                        np.ones((h, w))]).reshape(3, -1)
    for index, layer in enumerate(layers):
        M = camera.world_to_camera @ layer.pose
        homography = K @ M[:3, [0, 1, 3]] @ layer.tex_to_local
        warped_color = cv2.warpPerspective(layer.color, homography, (w, h), flags=cv2.INTER_LINEAR, borderValue=0)
        warped_alpha = cv2.warpPerspective(layer.alpha, homography, (w, h), flags=cv2.INTER_LINEAR, borderValue=0)
        color = warped_color + color * (1.0 - warped_alpha[..., None])
        normal, point = M[:3, 2], M[:3, 3]
        denominator = normal @ rays
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(np.abs(denominator) > 1e-12, (normal @ point) / denominator, 0.0).reshape(h, w)
        hit = (warped_alpha >= 0.5) & (z > 0)
        depth[hit] = z[hit]
        front[hit] = index
    return np.clip(color, 0.0, 1.0), depth, front


def warp_region(camera: Camera, layer: Layer, region: np.ndarray) -> np.ndarray:
    """A bool region of a layer's texture seen by ``camera`` (bilinear, cut at 0.5), ignoring occlusion."""
    h, w = camera.shape
    M = camera.world_to_camera @ layer.pose
    homography = camera.intrinsics.matrix @ M[:3, [0, 1, 3]] @ layer.tex_to_local
    return cv2.warpPerspective(region.astype(np.float32), homography, (w, h), flags=cv2.INTER_LINEAR) >= 0.5


def printed_pattern(rng: np.random.Generator, shape: tuple[int, int], strength: float, cell_px: float) -> np.ndarray:
    """A multiplicative print (h, w, 1) float32 around 1: coloured-ish value noise plus a few ink strokes."""
    from datagen.render.draw import value_noise

    noise = value_noise(rng, shape, cell_px, octaves=3)
    pattern = 1.0 + strength * np.clip(noise, -1.5, 1.5)
    ink = np.zeros(shape, np.uint8)
    for _ in range(max(4, int(shape[0] * shape[1] / 3000))):
        p0 = (int(rng.integers(0, shape[1])), int(rng.integers(0, shape[0])))
        p1 = (int(np.clip(p0[0] + rng.integers(-25, 26), 0, shape[1] - 1)), int(np.clip(p0[1] + rng.integers(-25, 26), 0, shape[0] - 1)))
        if rng.random() < 0.5:
            cv2.line(ink, p0, p1, 255, int(rng.integers(2, 4)), cv2.LINE_AA)
        else:
            cv2.circle(ink, p0, int(rng.integers(3, 8)), 255, int(rng.integers(2, 4)), cv2.LINE_AA)
    pattern = pattern * (1.0 - 0.45 * ink.astype(np.float32) / 255.0)
    return pattern[..., None].astype(np.float32)


def _straight(color_pm: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    return color_pm / np.maximum(alpha, 1e-6)[..., None]


@dataclass
class TrayAsset:
    color: np.ndarray  # premultiplied, all slots empty, with the print
    alpha: np.ndarray
    slot_regions: list[np.ndarray]
    slot_centers: list[tuple[float, float]]  # texture px (u, v)
    picks: list[tuple[int, np.ndarray, np.ndarray, int, int]]  # (slot id, premultiplied colour, alpha, y0, x0)
    task: str


def tray_asset(task_name: str, seed: int) -> TrayAsset:
    """The renderer's grid tray seen from straight above, without its pick objects, and its pick sprites."""
    import importlib

    from datagen.render.draw import Light
    from datagen.tasks import get_task

    spec = get_task(task_name)
    if spec.family != "grid_tray":
        raise UserError(f"benchmark task {task_name!r} is a {spec.family}, not a grid_tray")
    params = dict(spec.params)
    params["rows"] = [2, 3]
    params["cols"] = [2, 3]  # few, large slots: the object stays big enough in a 640x480 view
    params["lid"] = 0.0
    params["flaps"] = 0.0
    rng = np.random.default_rng(seed)
    light = Light.from_angles(float(rng.uniform(-150, -30)), float(rng.uniform(40, 65)), ambient=float(rng.uniform(0.4, 0.55)))
    module = importlib.import_module(f"datagen.render.{spec.family}")
    scene = module.build(params, rng, light, TEXTURE_SIDE, view_deg=0.0)
    alpha = scene.base_alpha.astype(np.float32)
    straight = _straight(scene.base_color, alpha)
    straight = np.clip(straight * printed_pattern(rng, alpha.shape, 0.22, 7.0), 0.0, 1.0)
    picks = []
    for pick in scene.picks:
        s = pick.sprite
        # a bold print (coarse noise + strokes): keypoints that survive the object's small size in the views
        obj = np.clip(s.color * printed_pattern(rng, s.alpha.shape, 0.45, 9.0), 0.0, 1.0)
        picks.append((pick.slot_id, (obj * s.alpha[..., None]).astype(np.float32), s.alpha.astype(np.float32), s.y0, s.x0))
    centers = [tuple(slot.params["center"]) for slot in scene.slots]
    return TrayAsset((straight * alpha[..., None]).astype(np.float32), alpha, [s.region for s in scene.slots], centers, picks, task_name)


def table_texture(prompt: str, seed: int, side: int = 1024) -> np.ndarray:
    """A table-top texture, RGB float32 (side, side, 3) in [0, 1]."""
    from datagen.outpaint.procedural import ProceduralOutpaint

    image, _ = ProceduralOutpaint(None).background(side, None, {"background": prompt, "style": "top-down"}, seed)
    return image.astype(np.float32) / 255.0


def _camera(rng: np.random.Generator, target: np.ndarray, azimuth: float, elevation: float, distance: float) -> Camera:
    az, el = np.deg2rad(azimuth), np.deg2rad(elevation)
    position = target + distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    f = float(rng.uniform(540, 600))
    h, w = IMAGE_SIZE
    intr = Intrinsics(f, f, w / 2 + float(rng.uniform(-6, 6)), h / 2 + float(rng.uniform(-6, 6)))
    return Camera(intr, look_at(position, target), IMAGE_SIZE)


def _in_view(camera: Camera, points: np.ndarray, margin: int = 12) -> bool:
    from slerp.geometry import apply_transform, project_points

    pixels, front = project_points(apply_transform(camera.world_to_camera, points), camera.intrinsics)
    h, w = camera.shape
    return bool(front.all() and (pixels[:, 0] > margin).all() and (pixels[:, 0] < w - margin).all()
                and (pixels[:, 1] > margin).all() and (pixels[:, 1] < h - margin).all())


def _to_u8(color: np.ndarray, rng: np.random.Generator, gain: float) -> np.ndarray:
    noisy = color * gain * 255.0 + rng.normal(0.0, 1.2, color.shape)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def _depth_mm(depth: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(depth * 1000.0), 0, 65535).astype(np.uint16)


class PlanarScene:
    """One planar scene: everything drawn from ``seed`` in a fixed order, then :meth:`write`."""

    def __init__(self, setting: str, seed: int) -> None:
        self.setting, self.seed = setting, seed
        self.rng = rng = np.random.default_rng(seed)
        self.task = str(TASKS[int(rng.integers(0, len(TASKS)))])
        self.asset = asset = tray_asset(self.task, int(rng.integers(0, 2 ** 31)))
        self.th, self.tw = asset.alpha.shape
        tray_w = float(rng.uniform(0.26, 0.32))
        self.mpp = tray_w / self.tw  # metres per texture px (tray and its objects share it)
        self.tray_pose = make_transform(rotation_z(float(rng.uniform(-0.3, 0.3))), np.array([0.0, 0.0, TRAY_HEIGHT_M]))
        self.tray_layer = Layer("tray", asset.color, asset.alpha, self.tray_pose, texture_frame(self.tw, self.th, self.mpp))
        self.demo_slot, self.obj_color, self.obj_alpha, self.oy0, self.ox0 = asset.picks[int(rng.integers(0, len(asset.picks)))]
        self.oh, self.ow = self.obj_alpha.shape
        self.obj_frame = texture_frame(self.ow, self.oh, self.mpp)
        self.other_picks = [p for p in asset.picks if p[0] != self.demo_slot] or [asset.picks[0]]
        self.free = [s for s in range(len(asset.slot_regions)) if s != self.demo_slot]
        self._sample_occupancy()
        self._sample_tables()
        self.human_start_pose = self.start_pose()
        self.robot_start_pose = self.start_pose()
        self.human_cam, human_pose_params = self.pick_camera(None, self.human_start_pose)
        self.robot_cam, _ = self.pick_camera(human_pose_params, self.robot_start_pose)

    def _sample_occupancy(self) -> None:
        rng, free = self.rng, self.free
        n_human = int(rng.integers(0, max(1, len(free) // 2) + 1))
        self.human_occupied = sorted(rng.choice(free, size=n_human, replace=False).tolist()) if n_human else []
        self.robot_occupied = list(self.human_occupied)
        if self.setting == "occupancy":
            for _ in range(20):
                n_robot = int(rng.integers(1, max(2, len(free) // 2 + 1) + 1))
                self.robot_occupied = sorted(rng.choice(free, size=min(n_robot, len(free) - 1), replace=False).tolist())
                if self.robot_occupied != self.human_occupied:
                    break

    def _sample_tables(self) -> None:
        rng = self.rng
        self.human_prompt = SURFACES[int(rng.integers(0, len(SURFACES)))]
        self.robot_prompt = self.human_prompt
        self.table_seed = int(rng.integers(0, 2 ** 31))
        self.robot_table_seed = self.table_seed
        if self.setting == "background":
            shift = int(rng.integers(1, len(SURFACES)))
            self.robot_prompt = SURFACES[(SURFACES.index(self.human_prompt) + shift) % len(SURFACES)]
            self.robot_table_seed = int(rng.integers(0, 2 ** 31))

    def slot_local(self, slot: int, sprite_y0: int, sprite_x0: int, sprite_hw: tuple[int, int], from_slot: int) -> np.ndarray:
        """Tray-local position (x, y) of a sprite drawn at (y0, x0) for ``from_slot``, moved to ``slot``."""
        centers = self.asset.slot_centers
        du = centers[slot][0] - centers[from_slot][0]
        dv = centers[slot][1] - centers[from_slot][1]
        cu = sprite_x0 + sprite_hw[1] / 2.0 + du
        cv = sprite_y0 + sprite_hw[0] / 2.0 + dv
        return np.array([(cu - self.tw / 2.0) * self.mpp, (self.th / 2.0 - cv) * self.mpp])

    def placed_pose(self, slot: int) -> np.ndarray:
        xy = self.slot_local(slot, self.oy0, self.ox0, (self.oh, self.ow), self.demo_slot)
        return self.tray_pose @ make_transform(np.eye(3), np.array([xy[0], xy[1], OBJECT_RISE_M]))

    def start_pose(self) -> np.ndarray:
        rng, mpp = self.rng, self.mpp
        angle = float(rng.uniform(0, 2 * np.pi))
        side = int(rng.integers(0, 3))  # left, right, front of the tray
        half_w, half_h = self.tw * mpp / 2, self.th * mpp / 2
        gap = max(self.oh, self.ow) * mpp * 0.75 + 0.015
        if side == 0:
            xy = (-half_w - gap, float(rng.uniform(-half_h, half_h) * 0.6))
        elif side == 1:
            xy = (half_w + gap, float(rng.uniform(-half_h, half_h) * 0.6))
        else:
            xy = (float(rng.uniform(-half_w, half_w) * 0.6), -half_h - gap)
        return make_transform(rotation_z(angle), np.array([xy[0], xy[1], OBJECT_REST_M]))

    def occupant_layers(self, occupied: list[int]) -> list[Layer]:
        layers = []
        for k, slot in enumerate(occupied):
            source_slot, color, alpha, y0, x0 = self.other_picks[k % len(self.other_picks)]
            xy = self.slot_local(slot, y0, x0, alpha.shape, source_slot)
            pose = self.tray_pose @ make_transform(np.eye(3), np.array([xy[0], xy[1], OBJECT_RISE_M]))
            layers.append(Layer(f"occupant_{slot}", color, alpha, pose, texture_frame(alpha.shape[1], alpha.shape[0], self.mpp)))
        return layers

    def table_layer(self, prompt: str, tseed: int) -> Layer:
        tex = table_texture(prompt, tseed)
        frame = texture_frame(tex.shape[1], tex.shape[0], TABLE_SIDE_M / tex.shape[1])
        return Layer("table", tex, np.ones(tex.shape[:2], np.float32), np.eye(4), frame)

    def tray_corners(self) -> np.ndarray:
        hw, hh = self.tw * self.mpp / 2, self.th * self.mpp / 2
        corners = np.array([[x, y, 0.0, 1.0] for x in (-hw, hw) for y in (-hh, hh)])
        return (self.tray_pose @ corners.T).T[:, :3]

    def object_corners(self, pose: np.ndarray) -> np.ndarray:
        hw, hh = self.ow * self.mpp / 2, self.oh * self.mpp / 2
        local = np.array([[x, y, 0.0, 1.0] for x in (-hw, hw) for y in (-hh, hh)])
        return (pose @ local.T).T[:, :3]

    def pick_camera(self, base: tuple[float, float, float] | None, start: np.ndarray) -> tuple[Camera, tuple[float, float, float]]:
        rng = self.rng
        target = np.array([0.0, 0.0, TRAY_HEIGHT_M]) + 0.3 * np.array([start[0, 3], start[1, 3], 0.0])
        needed = np.vstack([self.tray_corners(), self.object_corners(start)])
        for attempt in range(60):
            if base is None:
                az, el, dist = float(rng.uniform(-125, -55)), float(rng.uniform(55, 75)), float(rng.uniform(0.34, 0.42))
            elif self.setting == "view":
                sign = 1.0 if rng.random() < 0.5 else -1.0
                az = base[0] + sign * float(rng.uniform(15, 35))
                el = float(np.clip(base[1] + rng.uniform(-12, 12), 45, 82))
                dist = base[2] * float(rng.uniform(0.92, 1.12))
            else:
                az, el = base[0] + float(rng.uniform(-6, 6)), base[1] + float(rng.uniform(-4, 4))
                dist = base[2] * float(rng.uniform(0.96, 1.04))
            dist *= 1.0 + 0.02 * attempt  # back off until everything is in view
            camera = _camera(rng, target, az, el, dist)
            if _in_view(camera, needed):
                return camera, (az, el, dist)
        raise RuntimeError("no camera pose keeps the tray and the object in view")

    def obj_layer(self, pose: np.ndarray) -> Layer:
        return Layer("object", self.obj_color, self.obj_alpha, pose, self.obj_frame)

    def write(self, folder: Path) -> dict[str, Any]:
        """Render the three frames and write the folder; returns its summary (task, slot count, setting)."""
        rng = self.rng
        human_table = self.table_layer(self.human_prompt, self.table_seed)
        same_table = self.robot_prompt == self.human_prompt and self.robot_table_seed == self.table_seed
        robot_table = human_table if same_table else self.table_layer(self.robot_prompt, self.robot_table_seed)
        self.human_static = [human_table, self.tray_layer, *self.occupant_layers(self.human_occupied)]
        self.robot_static = [robot_table, self.tray_layer, *self.occupant_layers(self.robot_occupied)]
        gain_human = float(rng.uniform(0.97, 1.03))
        gain_robot = gain_human * (float(rng.uniform(0.85, 1.15)) if self.setting == "background" else float(rng.uniform(0.96, 1.04)))
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "gt").mkdir(exist_ok=True)
        hs_color, hs_depth, hs_front = render(self.human_cam, self.human_static + [self.obj_layer(self.human_start_pose)])
        he_color, he_depth, he_front = render(self.human_cam, self.human_static + [self.obj_layer(self.placed_pose(self.demo_slot))])
        r_color, r_depth, r_front = render(self.robot_cam, self.robot_static + [self.obj_layer(self.robot_start_pose)])
        noise_rng = np.random.default_rng(int(rng.integers(0, 2 ** 31)))
        write_image(folder / "human_start.jpg", _to_u8(hs_color, noise_rng, gain_human))
        write_image(folder / "human_end.jpg", _to_u8(he_color, noise_rng, gain_human))
        write_image(folder / "robot.jpg", _to_u8(r_color, noise_rng, gain_robot))
        for name, depth in (("human_start", hs_depth), ("human_end", he_depth), ("robot", r_depth)):
            _write_png16(folder / f"{name}_depth.png", _depth_mm(depth))
        intrinsics = {"human": self.human_cam.intrinsics.to_dict(), "robot": self.robot_cam.intrinsics.to_dict()}
        (folder / "intrinsics.json").write_text(json.dumps(intrinsics, indent=1) + "\n")
        return self._write_ground_truth(folder, hs_front, he_front, r_front)

    def _write_ground_truth(self, folder: Path, hs_front: np.ndarray, he_front: np.ndarray, r_front: np.ndarray) -> dict[str, Any]:
        """Human-frame masks (for the given-mask evaluation) and the robot view's slots, placed masks, transforms."""
        tray_index, object_index, robot_object_index = 1, len(self.human_static), len(self.robot_static)
        demo_slot, regions = self.demo_slot, self.asset.slot_regions
        human_slot = warp_region(self.human_cam, self.tray_layer, regions[demo_slot]) & (hs_front == tray_index)
        write_image(folder / "gt" / "human_slot.png", human_slot)
        write_image(folder / "gt" / "human_object.png", hs_front == object_index)
        write_image(folder / "gt" / "human_end_object.png", he_front == object_index)
        write_image(folder / "gt" / "robot_object.png", r_front == robot_object_index)
        robot_empty = [demo_slot] + [s for s in self.free if s not in self.robot_occupied]
        world_to_robot = self.robot_cam.world_to_camera
        slot_paths, placed_paths, transforms = [], [], []
        for slot in robot_empty:
            region = warp_region(self.robot_cam, self.tray_layer, regions[slot]) & (r_front == tray_index)
            if slot != demo_slot and region.sum() < 0.5 * warp_region(self.robot_cam, self.tray_layer, regions[slot]).sum():
                continue  # mostly hidden: not an empty slot the robot can see
            _, _, placed_front = render(self.robot_cam, self.robot_static + [self.obj_layer(self.placed_pose(slot))])
            write_image(folder / "gt" / f"slot_{slot}.png", region)
            write_image(folder / "gt" / f"placed_{slot}.png", placed_front == robot_object_index)
            slot_paths.append(f"gt/slot_{slot}.png")
            placed_paths.append(f"gt/placed_{slot}.png")
            moved = world_to_robot @ self.placed_pose(slot) @ invert_transform(self.robot_start_pose) @ invert_transform(world_to_robot)
            transforms.append([[round(float(v), 9) for v in row] for row in moved])
        gt = {
            "setting": self.setting, "task": self.task, "seed": int(self.seed),
            "robot_object_mask": "gt/robot_object.png", "robot_slot_masks": slot_paths, "transforms": transforms,
            "placed_object_masks": placed_paths,
            "human_masks": {"slot_mask": "gt/human_slot.png", "object_mask": "gt/human_object.png",
                            "end_object_mask": "gt/human_end_object.png"},
            "occupied": {"human": self.human_occupied, "robot": self.robot_occupied},
            "demonstrated_slot": int(demo_slot),
        }
        (folder / "gt.json").write_text(json.dumps(gt, indent=1) + "\n")
        return {"folder": str(folder), "task": self.task, "setting": self.setting, "slots": len(slot_paths)}


def build_scene(folder: Path, setting: str, seed: int) -> dict[str, Any]:
    """Write one planar scene folder; returns its summary (task, slot count, setting)."""
    if setting not in SETTINGS:
        raise UserError(f"--setting {setting!r} is unknown (use {', '.join(SETTINGS)})")
    return PlanarScene(setting, seed).write(Path(folder))


def _write_png16(path: Path, depth_mm: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", depth_mm)
    if not ok:
        raise RuntimeError(f"cv2 failed to encode {path}")
    atomic_write_bytes(path, buf.tobytes())
