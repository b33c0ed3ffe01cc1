"""A tiny ray-cast tabletop for the slerp tests: oriented boxes (a tray with walls and cavities,
a pick box, distractors) on a table, seen by pinhole cameras, with exact depth and masks."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from slerp.geometry import Intrinsics, make_transform, rotation_z

W, H = 160, 120
FLOOR, TOP = 0.008, 0.03  # tray cavity floor and top heights (m)


@dataclass
class Box:
    lo: np.ndarray  # (3,) in its frame
    hi: np.ndarray
    color: tuple[int, int, int]
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))  # box frame -> world
    label: int = 0


def camera_pose(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera -> world for a camera at ``eye`` looking at ``target`` (x right, y down, z forward)."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return make_transform(np.stack([right, down, forward], axis=1), eye)


def tray_boxes(pose: np.ndarray, rows: int = 2, cols: int = 3,
               seats: bool = False) -> tuple[list[Box], list[tuple[np.ndarray, np.ndarray]]]:
    """A tray 0.24 x 0.16 m with rows x cols cavities (or, with ``seats``, a flat top with marked squares);
    returns its boxes and each slot's (lo, hi) in the tray frame."""
    size = np.array([0.24, 0.16])
    rim = 0.02
    cell = (size - rim * np.array([cols + 1, rows + 1])) / np.array([cols, rows])
    colour = (150, 120, 90)
    if seats:
        boxes = [Box(np.array([0, 0, 0.0]), np.array([size[0], size[1], TOP]), colour, pose, 2)]
        slots = []
        for r in range(rows):
            for c in range(cols):
                lo = np.array([rim + c * (cell[0] + rim), rim + r * (cell[1] + rim), TOP])
                hi = np.array([lo[0] + cell[0], lo[1] + cell[1], TOP + 0.001])
                boxes.append(Box(lo, hi, (60, 60, 200), pose, 2))
                slots.append((lo, hi))
        boxes.append(Box(np.array([0.003, 0.003, TOP]), np.array([0.017, 0.017, TOP + 0.002]), (40, 40, 40), pose, 2))
        return boxes, slots
    boxes = [Box(np.array([0, 0, 0.0]), np.array([size[0], size[1], FLOOR]), colour, pose, 2)]
    cavs = []
    for r in range(rows + 1):  # full-width strips between cavity rows
        y0 = r * (cell[1] + rim)
        boxes.append(Box(np.array([0, y0, FLOOR]), np.array([size[0], y0 + rim, TOP]), colour, pose, 2))
    for r in range(rows):
        y0 = rim + r * (cell[1] + rim)
        for c in range(cols + 1):
            x0 = c * (cell[0] + rim)
            boxes.append(Box(np.array([x0, y0, FLOOR]), np.array([x0 + rim, y0 + cell[1], TOP]), colour, pose, 2))
        for c in range(cols):
            x0 = rim + c * (cell[0] + rim)
            cavs.append((np.array([x0, y0, FLOOR]), np.array([x0 + cell[0], y0 + cell[1], TOP])))
    # a dark mark near one corner breaks the tray's symmetry for appearance
    boxes.append(Box(np.array([0.003, 0.003, TOP]), np.array([0.017, 0.017, TOP + 0.002]), (40, 40, 40), pose, 2))
    return boxes, cavs


def ray_cast(boxes: list[Box], cam_to_world: np.ndarray, k: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(depth (H, W) m, labels (H, W) int (0 table), rgb) with Lambert-ish shading per face."""
    u, v = np.meshgrid(np.arange(W) + 0.0, np.arange(H) + 0.0)
    rays_cam = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1).reshape(-1, 3)
    rot, eye = cam_to_world[:3, :3], cam_to_world[:3, 3]
    dirs = rays_cam @ rot.T
    t_best = np.where(dirs[:, 2] < 0, -eye[2] / np.minimum(dirs[:, 2], -1e-9), np.inf)  # table z = 0
    label = np.zeros(len(dirs), np.int64)
    rgb = np.tile(np.array([200, 200, 195], np.float64), (len(dirs), 1))
    table_hit = eye[None] + t_best[:, None] * dirs
    checker = ((np.floor(table_hit[:, 0] / 0.05) + np.floor(table_hit[:, 1] / 0.05)) % 2) * 25
    rgb -= checker[:, None]
    for box in boxes:
        inv = np.linalg.inv(box.pose)
        o = inv[:3, :3] @ eye + inv[:3, 3]
        d = dirs @ inv[:3, :3].T
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (box.lo[None] - o[None]) / d
            t2 = (box.hi[None] - o[None]) / d
        tmin = np.nanmax(np.minimum(t1, t2), axis=1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (tmax >= tmin) & (tmin > 0) & (tmin < t_best)
        axis = np.nanargmax(np.minimum(t1, t2), axis=1)
        shade = np.array([0.8, 0.65, 1.0])[axis]
        t_best[hit] = tmin[hit]
        label[hit] = box.label
        rgb[hit] = np.array(box.color, np.float64)[None] * shade[hit, None]
    depth = (t_best * rays_cam[:, 2]).reshape(H, W)  # z in the camera frame: rays have z = 1
    depth[~np.isfinite(depth)] = 0
    return depth, label.reshape(H, W), np.clip(rgb, 0, 255).astype(np.uint8).reshape(H, W, 3)


def opening_mask(pose: np.ndarray, lo: np.ndarray, hi: np.ndarray, cam_to_world: np.ndarray, k: Intrinsics,
                 scene_depth: np.ndarray) -> np.ndarray:
    """Pixels that see the cavity's top opening (the slot) unoccluded."""
    corners = np.array([[lo[0], lo[1], TOP], [hi[0], lo[1], TOP], [hi[0], hi[1], TOP], [lo[0], hi[1], TOP]])
    world = corners @ pose[:3, :3].T + pose[:3, 3]
    inv = np.linalg.inv(cam_to_world)
    cam = world @ inv[:3, :3].T + inv[:3, 3]
    px = np.stack([k.fx * cam[:, 0] / cam[:, 2] + k.cx, k.fy * cam[:, 1] / cam[:, 2] + k.cy], 1)
    mask = np.zeros((H, W), np.uint8)
    cv2.fillConvexPoly(mask, np.rint(px).astype(np.int32), 1)
    return (mask > 0) & (scene_depth >= cam[:, 2].min() - 0.01)


@dataclass
class Layout:
    tray_pose: np.ndarray
    object_pose: np.ndarray
    camera: np.ndarray


def object_box(pose: np.ndarray) -> Box:
    return Box(np.array([-0.02, -0.015, 0.0]), np.array([0.02, 0.015, 0.035]), (40, 160, 60), pose, 1)


def in_cavity_pose(tray_pose: np.ndarray, cavity: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    lo, hi = cavity
    seat = hi[2] > TOP  # a marked seat: the object rests on the mark, in a cavity on its floor
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] if seat else FLOOR])
    return tray_pose @ make_transform(np.eye(3), centre)


def planar_pose(x: float, y: float, yaw_deg: float) -> np.ndarray:
    return make_transform(rotation_z(np.deg2rad(yaw_deg)), np.array([x, y, 0.0]))


def sensor(depth: np.ndarray, rgb: np.ndarray, rng: np.random.Generator, gain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth noise growing with distance, holes at depth edges, a colour gain."""
    noisy = depth + rng.normal(0, 1, depth.shape) * 0.0015 * (depth / 0.5) ** 2
    jump = np.zeros(depth.shape, bool)
    jump[:, 1:] |= np.abs(np.diff(depth, axis=1)) > 0.01
    jump[1:, :] |= np.abs(np.diff(depth, axis=0)) > 0.01
    noisy[jump & (rng.random(depth.shape) < 0.6)] = 0
    return noisy, np.clip(rgb * gain, 0, 255).astype(np.uint8)


def write_scene(folder: Path, slot_index: int = 1, seed: int = 0, video: bool = False, noise: bool = False,
                occupied: tuple[int, ...] = (), seats: bool = False) -> dict:
    """A scene folder: stills (and optionally a video), intrinsics, gt.json with masks and transforms."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    k = Intrinsics(150.0 * W / 160, 150.0 * W / 160, W / 2, H / 2)
    jitter = (lambda a: rng.uniform(-a, a)) if seed else (lambda a: 0.0)
    human_tray = planar_pose(0.0, 0.0, jitter(20))
    robot_tray = planar_pose(0.03 + jitter(0.03), -0.02 + jitter(0.03), 25.0 + jitter(60))
    human_cam = camera_pose(np.array([0.12 + jitter(0.1), -0.25 + jitter(0.05), 0.42 + jitter(0.05)]), np.array([0.1, 0.06, 0.0]))
    robot_cam = camera_pose(np.array([0.35 + jitter(0.1), -0.15 + jitter(0.1), 0.45 + jitter(0.05)]), np.array([0.12, 0.06, 0.0]))
    human_object = planar_pose(0.1 + jitter(0.03), -0.08, 10.0 + jitter(40))
    robot_object = planar_pose(-0.02 + jitter(0.02), -0.09 + jitter(0.02), -30.0 + jitter(60))
    distractor = Box(np.array([-0.015, -0.015, 0]), np.array([0.015, 0.015, 0.06]), (170, 60, 60), planar_pose(0.3, 0.2, 5), 3)
    tray_h, cavs = tray_boxes(human_tray, seats=seats)
    tray_r, _ = tray_boxes(robot_tray, seats=seats)
    tray_r = tray_r + [Box(np.array([-0.02, -0.015, 0.0]), np.array([0.02, 0.015, 0.035]), (90, 90, 160),
                           in_cavity_pose(robot_tray, cavs[i]), 5) for i in occupied]
    frames = {}
    for name, cam, boxes in (("human_start", human_cam, [*tray_h, object_box(human_object), distractor]),
                             ("human_end", human_cam, [*tray_h, object_box(in_cavity_pose(human_tray, cavs[slot_index])), distractor]),
                             ("robot", robot_cam, [*tray_r, object_box(robot_object), distractor]),
                             ("robot_end", robot_cam, [*tray_r, object_box(in_cavity_pose(robot_tray, cavs[slot_index])), distractor])):
        frames[name] = ray_cast(boxes, cam, k)
    robot_slots = [opening_mask(robot_tray, lo, hi, robot_cam, k, frames["robot"][0]) for lo, hi in cavs]
    order = [slot_index] + [i for i in range(len(cavs)) if i != slot_index and i not in occupied]
    transforms = []
    world_to_robot = np.linalg.inv(robot_cam)
    for index in order:
        placed = in_cavity_pose(robot_tray, cavs[index])
        transforms.append((world_to_robot @ placed @ np.linalg.inv(robot_object) @ robot_cam).tolist())
    gt_dir = folder / "gt"
    gt_dir.mkdir(exist_ok=True)

    def save_mask(name: str, mask: np.ndarray) -> str:
        cv2.imwrite(str(gt_dir / name), mask.astype(np.uint8) * 255)
        return f"gt/{name}"

    human_slot = opening_mask(human_tray, *cavs[slot_index], human_cam, k, frames["human_start"][0])
    if video:
        video_info = write_video(folder, frames, human_cam, k, tray_h, distractor, human_object,
                                 in_cavity_pose(human_tray, cavs[slot_index]), rng if noise else None)
    if noise:
        robot_gain = np.array([1.1, 0.95, 0.85])
        gains = {"human_start": np.ones(3), "human_end": np.ones(3), "robot": robot_gain, "robot_end": robot_gain}
        for name, (depth, labels, rgb) in list(frames.items()):
            frames[name] = (*sensor(depth, rgb, rng, gains[name]), labels)
            frames[name] = (frames[name][0], labels, frames[name][1])
    for name, (depth, _, rgb) in frames.items():
        cv2.imwrite(str(folder / f"{name}.jpg"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
        cv2.imwrite(str(folder / f"{name}_depth.png"), np.rint(depth * 1000).astype(np.uint16))
    (folder / "intrinsics.json").write_text(json.dumps({c: k.to_dict() for c in ("human", "robot")}))
    gt = {"robot_object_mask": save_mask("robot_object.png", frames["robot"][1] == 1),
          "robot_slot_masks": [save_mask(f"slot_{i}.png", robot_slots[j]) for i, j in enumerate(order)],
          "transforms": transforms,
          "placed_object_masks": [save_mask(f"placed_{i}.png", robot_slots[j]) for i, j in enumerate(order)],
          "human_masks": {"slot_mask": save_mask("human_slot.png", human_slot),
                          "object_mask": save_mask("human_object.png", frames["human_start"][1] == 1),
                          "end_object_mask": save_mask("human_end_object.png", frames["human_end"][1] == 1)},
          "robot_end_object_mask": save_mask("robot_end_object.png", frames["robot_end"][1] == 1),
          "setting": "view"}
    if video:
        gt["video"] = video_info
    (folder / "gt.json").write_text(json.dumps(gt))
    return gt


def write_video(folder: Path, frames: dict, cam: np.ndarray, k: Intrinsics, tray: list[Box], distractor: Box,
                start_pose: np.ndarray, end_pose: np.ndarray, rng: np.random.Generator | None) -> dict:
    """3 still frames, a hand box carrying the object from its start to its end pose in 6 frames, 3 still frames."""
    (folder / "human_depth").mkdir(exist_ok=True)
    writer = cv2.VideoWriter(str(folder / "human.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10, (W, H))
    sequence = [frames["human_start"]] * 3
    hand_from = planar_pose(0.45, -0.2, 0)
    for step in range(6):
        a = step / 5
        obj = start_pose.copy()
        obj[:3, 3] = (1 - a) * start_pose[:3, 3] + a * end_pose[:3, 3] + np.array([0, 0, 0.04 * np.sin(np.pi * a)])
        hand = hand_from.copy()
        hand[:3, 3] = obj[:3, 3] + np.array([0.0, 0.0, 0.035])
        hand_box = Box(np.array([-0.03, -0.03, 0]), np.array([0.03, 0.03, 0.03]), (220, 170, 150), hand, 4)
        sequence.append(ray_cast([*tray, object_box(obj), distractor, hand_box], cam, k))
    sequence += [frames["human_end"]] * 3
    for index, (depth, _, rgb) in enumerate(sequence):
        if rng is not None:
            depth, rgb = sensor(depth, rgb, rng, np.ones(3))
        writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(folder / "human_depth" / f"{index:06d}.png"), np.rint(depth * 1000).astype(np.uint16))
    writer.release()
    return {"start_frame": 0, "end_frame": 9, "frames": len(sequence)}
