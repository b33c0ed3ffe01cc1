"""``slerp benchmark``: 3-D RGB-D scene folders with exact ground truth, from :mod:`datagen.scene3d`.

A scene is a textured table, a tray with identical slots (recessed cavities or flat seats), a pick
object (a box or cylinder of a few cm, textured or weakly textured) and distractors, ray cast with
pinhole cameras; a hand and arm carry the object into its slot in the human video. Between the
video and the robot view the tray moves and turns, the object and distractors rest elsewhere, and
the light and white balance change. Settings (paper Table 1) add: ``view`` (another robot
viewpoint), ``background`` (another table and a stronger light change), ``occupancy`` (other slots
occupied). Depth is sensor-like (noise growing with distance, mm steps, holes at depth edges).

Folder (written atomically; a folder with ``gt.json`` is kept on a rerun)::

    human.mp4  human_depth/NNNNNN.png          the video (mp4v) and one uint16 mm depth per frame
    human_start.jpg  human_end.jpg  robot.jpg  robot_end.jpg  + *_depth.png   stills (uint16 mm, 0 = none)
    intrinsics.json  extrinsics.json (robot camera -> base = world: table z = 0, z up)
    gt.json  gt/*.png                                                         masks as 0/255 PNGs

``gt.json`` ``transforms[i]`` moves the object, in the robot camera frame (metres), from where
``robot.jpg`` shows it into robot slot i (the demonstrated slot first) with the demonstrated pose.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from datagen.scene3d.layout import SceneSpec, Variation, sample_scene
from datagen.scene3d.sensor import DEFAULT_COLOR, DEFAULT_DEPTH
from datagen.scene3d.video import PHASES, HumanVideo
from datagen.scene3d.views import OBJECT_ENTITY, camera_motion, robot_views, slot_mask
from slotnet.errors import UserError
from slotnet.fsutil import atomic_directory, remove_leftover_temporaries
from slotnet.imageio import encode_jpeg, encode_mask_png

SETTINGS = ("view", "background", "occupancy")
VARIATIONS = {"view": Variation(new_viewpoint=True, new_table=False, new_occupancy=False),
              "background": Variation(new_viewpoint=False, new_table=True, new_occupancy=False),
              "occupancy": Variation(new_viewpoint=False, new_table=False, new_occupancy=True)}
VIDEO_FPS = 15
VIDEO_CODEC = "mp4v"


def _matrix(matrix: np.ndarray) -> list[list[float]]:
    return [[round(float(v), 9) for v in row] for row in matrix]


def _png16(depth_mm: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", depth_mm, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("cv2 failed to encode a 16-bit PNG")
    return buf.tobytes()


class _SceneWriter:
    """Writes the files of one scene into a (temporary) folder; all sensor noise from one stream."""

    def __init__(self, folder: Path, seed: int) -> None:
        self.folder = folder
        self.noise = np.random.default_rng([seed, 2])
        (folder / "gt").mkdir(parents=True)
        (folder / "human_depth").mkdir()

    def sensed(self, rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return DEFAULT_COLOR.measure(rgb, self.noise), DEFAULT_DEPTH.measure(depth, self.noise)

    def still(self, name: str, rgb8: np.ndarray, depth_mm: np.ndarray, depth_png: bytes | None = None) -> None:
        """``name``.jpg and its depth PNG (``depth_png``: the already encoded bytes of ``depth_mm``)."""
        (self.folder / f"{name}.jpg").write_bytes(encode_jpeg(rgb8))
        (self.folder / f"{name}_depth.png").write_bytes(_png16(depth_mm) if depth_png is None else depth_png)

    def mask(self, name: str, mask: np.ndarray) -> str:
        (self.folder / "gt" / f"{name}.png").write_bytes(encode_mask_png(mask))
        return f"gt/{name}.png"


def _write_video(writer: _SceneWriter, spec: SceneSpec) -> dict[str, Any]:
    """human.mp4, human_depth/, the two stills and the human masks; returns the gt ``video`` / ``human_masks``."""
    video = HumanVideo(spec)
    camera = spec.human.camera
    path = writer.folder / "human.mp4"
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*VIDEO_CODEC), VIDEO_FPS, (camera.width, camera.height))
    if not out.isOpened():
        raise RuntimeError(f"cv2.VideoWriter cannot open {path} with codec {VIDEO_CODEC}")
    start, end = 0, video.phase_start("still_end")
    hand_frames: list[int] = []
    masks: dict[str, str] = {}
    try:
        for item in video.frames():
            rgb8, depth_mm = writer.sensed(item.frame.rgb, item.frame.depth)
            out.write(cv2.cvtColor(rgb8, cv2.COLOR_RGB2BGR))
            depth_png = _png16(depth_mm)
            (writer.folder / "human_depth" / f"{item.index:06d}.png").write_bytes(depth_png)
            if item.frame.mask("hand").any():
                hand_frames.append(item.index)
            if item.index == start:
                writer.still("human_start", rgb8, depth_mm, depth_png)
                masks["object_mask"] = writer.mask("human_object", item.frame.mask(OBJECT_ENTITY))
                masks["slot_mask"] = writer.mask("human_slot", slot_mask(spec, spec.human, item.frame, spec.demo_slot))
            if item.index == end:
                writer.still("human_end", rgb8, depth_mm, depth_png)
                masks["end_object_mask"] = writer.mask("human_end_object", item.frame.mask(OBJECT_ENTITY))
    finally:
        out.release()
    timeline = {"start_frame": start, "end_frame": end, "frames": video.n_frames, "fps": VIDEO_FPS,
                "hand_visible_frames": [hand_frames[0], hand_frames[-1]] if hand_frames else None,
                "phases": {name: video.phase_start(name) for name, _ in PHASES},
                "jitter_px": [list(video.jitter(k)) for k in range(video.n_frames)]}
    return {"video": timeline, "human_masks": {k: masks[k] for k in ("slot_mask", "object_mask", "end_object_mask")}}


def _tray_entry(spec: SceneSpec, robot_slots: list[int]) -> dict[str, Any]:
    """The tray's description; ``symmetric_slots``: the indices into ``robot_slot_masks`` of the visible empty
    slots that the slot layout's symmetry turns carry the demonstrated slot onto (a mirror slot)."""
    tray = spec.tray
    poses = {name: _matrix(view.camera.world_to_camera @ view.tray_pose) for name, view in (("human", spec.human), ("robot", spec.robot))}
    robot_index = {slot: index for index, slot in enumerate(robot_slots)}
    symmetric = [robot_index[k] for k in tray.symmetric_slots(spec.demo_slot) if k in robot_index]
    return {"kind": tray.kind, "slot_shape": tray.shape, "slot_count": tray.n_slots,
            "plain": tray.material.texture is None, "detail": tray.detail_kind, "symmetric_slots": symmetric,
            "slot_size_m": [round(float(2 * v), 6) for v in tray.slot_half], "cavity_depth_m": round(tray.top_z - tray.floor_z, 6),
            "pose_in_camera": poses, "pose_in_world": {"human": _matrix(spec.human.tray_pose), "robot": _matrix(spec.robot.tray_pose)}}


def write_scene(folder: Path, spec: SceneSpec, setting: str) -> dict[str, Any]:
    """Every file of one scene into ``folder`` (which must not exist yet); returns gt.json's content."""
    writer = _SceneWriter(folder, spec.seed)
    human = _write_video(writer, spec)
    robot = robot_views(spec)
    writer.still("robot", *writer.sensed(robot.start.rgb, robot.start.depth))
    writer.still("robot_end", *writer.sensed(robot.end.rgb, robot.end.depth))
    intrinsics = {"human": spec.human.camera.intrinsics_dict(), "robot": spec.robot.camera.intrinsics_dict()}
    (folder / "intrinsics.json").write_text(json.dumps(intrinsics, indent=1) + "\n")
    # the robot's base frame is the world frame: on the table (z = 0), z up
    extrinsics = {"camera_to_base": _matrix(spec.robot.camera.camera_to_world)}
    (folder / "extrinsics.json").write_text(json.dumps(extrinsics, indent=1) + "\n")
    gt = {
        "setting": setting,
        "seed": int(spec.seed),
        "robot_object_mask": writer.mask("robot_object", robot.start.mask(OBJECT_ENTITY)),
        "robot_slot_masks": [writer.mask(f"slot_{k}", m) for k, m in zip(robot.slots, robot.slot_masks, strict=True)],
        "transforms": [_matrix(camera_motion(spec, k)) for k in robot.slots],
        "placed_object_masks": [writer.mask(f"placed_{k}", m) for k, m in zip(robot.slots, robot.placed_masks, strict=True)],
        **human,
        "robot_end": {"image": "robot_end.jpg", "depth": "robot_end_depth.png", "object_mask": f"gt/placed_{robot.slots[0]}.png"},
        "demonstrated_slot": int(spec.demo_slot),
        "robot_slots": robot.slots,
        "occupied": {"human": spec.human.occupied, "robot": spec.robot.occupied},
        "object": spec.obj.metadata(),
        "distractors": {"human": [d.metadata() for d, _ in spec.human.distractors]},
        "tray": _tray_entry(spec, robot.slots),
        "cameras": {"human": {"camera_to_world": _matrix(spec.human.camera.camera_to_world), **spec.human.camera_params},
                    "robot": {"camera_to_world": _matrix(spec.robot.camera.camera_to_world), **spec.robot.camera_params}},
        "sensor": {"depth_sigma_m_at_0_5m": DEFAULT_DEPTH.sigma_ref_m, "depth_edge_jump_m": DEFAULT_DEPTH.edge_jump_m},
    }
    (folder / "gt.json").write_text(json.dumps(gt, indent=1) + "\n")
    return gt


def build_scene(folder: str | Path, setting: str, seed: int) -> dict[str, Any]:
    """Write one scene folder atomically (replacing an old one); returns its summary."""
    if setting not in SETTINGS:
        raise UserError(f"--setting {setting!r} is unknown (use {', '.join(SETTINGS)})")
    folder = Path(folder)
    remove_leftover_temporaries(folder)  # what a killed run left behind
    spec = sample_scene(seed, VARIATIONS[setting])
    with atomic_directory(folder) as tmp:
        gt = write_scene(tmp, spec, setting)
    return {"folder": str(folder), "setting": setting, "slots": len(gt["robot_slot_masks"]), "tray": spec.tray.kind}


def build_benchmark(out: str | Path, setting: str, n: int, seed: int = 0) -> list[dict[str, Any]]:
    """``n`` scene folders OUT/<setting>_<k>; a folder whose gt.json exists is kept (resume)."""
    from slotnet.seeding import derive_seed

    out = Path(out)
    summaries = []
    for k in range(n):
        folder = out / f"{setting}_{k:04d}"
        if (folder / "gt.json").is_file():
            summaries.append({"folder": str(folder), "setting": setting, "resumed": True})
            continue
        summaries.append(build_scene(folder, setting, derive_seed(seed, "slerp-benchmark", setting, k)))
    return summaries
