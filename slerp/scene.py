"""Scene folders: reading and validating one demonstration + robot view.

    SCENE/human_start.jpg  human_end.jpg  robot.jpg                    RGB (any size; the three may differ)
    SCENE/human_start_depth.png  human_end_depth.png  robot_depth.png   uint16 millimetres, 0 = no depth
    SCENE/intrinsics.json   {"human": {"fx":..,"fy":..,"cx":..,"cy":..}, "robot": {...}}   pixels
    SCENE/human.mp4  SCENE/human_depth/NNNNNN.png   the human RGB-D video instead of the two human stills
    SCENE/extrinsics.json   optional: the robot camera's camera-to-base 4x4
    SCENE/gt.json           optional, for evaluation only

``human_source``: ``stills`` reads human_start/human_end, ``video`` the video (its start and end
frames chosen by :func:`slerp.video_demo.choose_frames`), ``auto`` the stills when both exist, else
the video. From a video, ``Scene.extra`` holds ``video_choice`` (the chosen frames, with the reduced
video :class:`slerp.video_demo.VideoFrames`: quarter-resolution grey frames and depths, half-resolution
RGB); the full-resolution frames are not kept.

Every problem is a :class:`UserError` whose one line names the file and the field. Depth files may
be absent only when the caller can estimate depth (``allow_missing_depth``): the arrays are None then.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slerp.geometry import Intrinsics
from slotnet.errors import UserError
from slotnet.fsutil import read_json_object
from slotnet.imageio import read_image, read_mask
from slotnet.video import read_depth_folder, read_depth_png, read_video_frames

FRAMES = ("human_start", "human_end", "robot")
INTRINSIC_FIELDS = ("fx", "fy", "cx", "cy")


@dataclass
class Scene:
    """One scene. Images RGB uint8 (H, W, 3); depths float32 (H, W) metres (0 = none) or None."""

    folder: Path
    images: dict[str, np.ndarray]
    depths: dict[str, np.ndarray | None]
    intrinsics: dict[str, Intrinsics]  # "human" (both human frames) and "robot"
    gt: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def camera(self, frame: str) -> Intrinsics:
        return self.intrinsics["robot" if frame == "robot" else "human"]

    def shape(self, frame: str) -> tuple[int, int]:
        return tuple(self.images[frame].shape[:2])  # type: ignore[return-value]


def read_depth(path: Path, shape: tuple[int, int], image_name: str) -> np.ndarray:
    """A uint16 millimetre PNG -> float32 (H, W) metres; checks the size against its image."""
    if not path.is_file():
        raise UserError(f"depth {path} does not exist")
    depth = read_depth_png(path)
    if depth.shape != tuple(shape):
        raise UserError(f"{path}: depth is {depth.shape[1]}x{depth.shape[0]} but {image_name} is {shape[1]}x{shape[0]}")
    return depth


def parse_intrinsics(path: Path) -> dict[str, Intrinsics]:
    """intrinsics.json -> {"human": Intrinsics, "robot": Intrinsics}; fields must be finite, fx/fy > 0."""
    if not path.is_file():
        raise UserError(f"intrinsics {path} does not exist")
    data = read_json_object(path)
    out: dict[str, Intrinsics] = {}
    for camera in ("human", "robot"):
        entry = data.get(camera)
        if not isinstance(entry, dict):
            raise UserError(f"{path}: field {camera} is missing or not an object with fx, fy, cx, cy")
        values = {}
        for name in INTRINSIC_FIELDS:
            value = entry.get(name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise UserError(f"{path}: field {camera}.{name} must be a finite number, got {value!r}")
            if name in ("fx", "fy") and value <= 0:
                raise UserError(f"{path}: field {camera}.{name} must be > 0, got {value!r}")
            values[name] = float(value)
        out[camera] = Intrinsics(**values)
    return out


def _check_principal_point(path: Path, camera: str, intrinsics: Intrinsics, shape: tuple[int, int]) -> None:
    h, w = shape
    # the principal point may lie off-centre, but a point far outside the image means wrong units or a swapped field
    if not (-0.5 * w <= intrinsics.cx <= 1.5 * w):
        raise UserError(f"{path}: field {camera}.cx = {intrinsics.cx} is far outside the {w} px wide image")
    if not (-0.5 * h <= intrinsics.cy <= 1.5 * h):
        raise UserError(f"{path}: field {camera}.cy = {intrinsics.cy} is far outside the {h} px high image")


def find_image(folder: Path, stem: str) -> Path:
    """``stem.jpg`` (or .jpeg / .png) in ``folder``; UserError naming the expected file when absent."""
    for suffix in (".jpg", ".jpeg", ".png"):
        candidate = folder / f"{stem}{suffix}"
        if candidate.is_file():
            return candidate
    raise UserError(f"{folder / (stem + '.jpg')} does not exist (scene folder {folder})")


def read_extrinsics(path: Path) -> np.ndarray | None:
    """extrinsics.json -> the robot camera's camera-to-base (4, 4), or None when the file is absent."""
    if not path.is_file():
        return None
    data = read_json_object(path)
    matrix = data.get("camera_to_base")
    array = np.asarray(matrix, dtype=np.float64) if isinstance(matrix, list) else None
    if array is None or array.shape != (4, 4) or not np.all(np.isfinite(array)):
        raise UserError(f"{path}: field camera_to_base must be a finite 4x4 matrix (the robot camera's pose in the base frame)")
    rotation = array[:3, :3]
    rigid = np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) and np.linalg.det(rotation) > 0
    if not rigid or not np.allclose(array[3], [0, 0, 0, 1]):
        raise UserError(f"{path}: field camera_to_base must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    return array


def human_video_paths(folder: Path, human_source: str, video: str | None, depth_dir: str | None) -> tuple[Path, Path] | None:
    """(video, depth folder) when the human frames come from the video, None for the stills."""
    if video is not None or depth_dir is not None:
        if video is None or depth_dir is None:
            raise UserError("give both --human-video and --human-depth")
        return Path(video), Path(depth_dir)
    stills = all(any((folder / f"{frame}{suffix}").is_file() for suffix in (".jpg", ".jpeg", ".png"))
                 for frame in ("human_start", "human_end"))
    has_video = (folder / "human.mp4").is_file()
    if human_source == "stills" or (human_source == "auto" and (stills or not has_video)):
        return None
    if not has_video:
        raise UserError(f"{folder / 'human.mp4'} does not exist (human_source={human_source})")
    return folder / "human.mp4", folder / "human_depth"


def load_scene(folder: str | Path, allow_missing_depth: bool = False, with_gt: bool = False, human_source: str = "auto",
               video_cfg: Any = None, human_video: str | None = None, human_depth: str | None = None) -> Scene:
    """Read and validate a scene folder (see the module docstring); ``video_cfg`` holds the ``video`` keys."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"scene folder {folder} does not exist")
    paths = human_video_paths(folder, human_source, human_video, human_depth)
    images: dict[str, np.ndarray] = {}
    depths: dict[str, np.ndarray | None] = {}
    extra: dict[str, Any] = {}
    frames = FRAMES if paths is None else ("robot",)
    if paths is not None:
        from slerp.video_demo import choose_frames

        video_frames = read_video_frames(paths[0])
        video_depths = read_depth_folder(paths[1], len(video_frames), video_frames[0].shape[:2], paths[0])
        choice = choose_frames(video_frames, video_depths, video_cfg, str(paths[0]))
        images["human_start"], images["human_end"] = video_frames[choice.start_frame], video_frames[choice.end_frame]
        depths["human_start"], depths["human_end"] = choice.start_depth, choice.end_depth
        reduced = choice.video
        assert reduced is not None
        # the full frames are dropped here: the later stages read the reduced ones (a 90-frame VGA video is ~200 MB)
        extra.update(video_choice=choice, video_path=str(paths[0]))
    for frame in frames:
        images[frame] = read_image(find_image(folder, frame))
    if images["human_start"].shape != images["human_end"].shape:
        s, e = images["human_start"].shape, images["human_end"].shape
        raise UserError(f"{folder / 'human_end.jpg'}: human_end is {e[1]}x{e[0]} but human_start is {s[1]}x{s[0]} "
                        "(the two human frames come from one camera)")
    for frame in frames:
        path = folder / f"{frame}_depth.png"
        if not path.is_file() and allow_missing_depth:
            depths[frame] = None
            continue
        depths[frame] = read_depth(path, images[frame].shape[:2], f"{frame} image")
    intrinsics_path = folder / "intrinsics.json"
    intrinsics = parse_intrinsics(intrinsics_path)
    _check_principal_point(intrinsics_path, "human", intrinsics["human"], images["human_start"].shape[:2])
    _check_principal_point(intrinsics_path, "robot", intrinsics["robot"], images["robot"].shape[:2])
    extra["extrinsics"] = read_extrinsics(folder / "extrinsics.json")
    gt = load_gt(folder, images["robot"].shape[:2]) if with_gt else None
    return Scene(folder, images, depths, intrinsics, gt, extra)


def load_gt(folder: Path, robot_shape: tuple[int, int]) -> dict[str, Any]:
    """gt.json -> {"robot_object_mask": bool (H,W), "robot_slot_masks": [bool (H,W)], "transforms": [(4,4)],
    "placed_object_masks": [bool (H,W)], "setting": str | None}; paths are relative to the folder."""
    path = folder / "gt.json"
    if not path.is_file():
        raise UserError(f"ground truth {path} does not exist")
    data = read_json_object(path)

    def mask_list(key: str) -> list[np.ndarray]:
        value = data.get(key)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise UserError(f"{path}: field {key} must be a non-empty list of PNG paths")
        return [read_mask(folder / v, robot_shape) for v in value]

    if not isinstance(data.get("robot_object_mask"), str):
        raise UserError(f"{path}: field robot_object_mask must be a PNG path")
    object_mask = read_mask(folder / data["robot_object_mask"], robot_shape)
    slots = mask_list("robot_slot_masks")
    placed = mask_list("placed_object_masks")
    transforms = parse_transforms(path, data.get("transforms"), len(slots)) if "transforms" in data else None
    placed_clouds = None
    if transforms is None:
        placed_clouds = paper_placed_clouds(folder, placed, path)
    elif len(placed) != len(slots):
        raise UserError(f"{path}: field placed_object_masks has {len(placed)} entries, robot_slot_masks {len(slots)}")
    setting = data.get("setting")
    return {"robot_object_mask": object_mask, "robot_slot_masks": slots, "transforms": transforms,
            "placed_object_masks": placed, "placed_clouds": placed_clouds,
            "setting": setting if isinstance(setting, str) else None, "has_human_masks": isinstance(data.get("human_masks"), dict)}


def parse_transforms(path: Path, raw: Any, count: int) -> list[np.ndarray]:
    if not isinstance(raw, list) or len(raw) != count:
        raise UserError(f"{path}: field transforms must be a list of {count} 4x4 matrices (one per slot)")
    transforms = []
    for index, matrix in enumerate(raw):
        array = np.asarray(matrix, dtype=np.float64) if isinstance(matrix, list) else None
        if array is None or array.shape != (4, 4) or not np.all(np.isfinite(array)):
            raise UserError(f"{path}: field transforms[{index}] must be a finite 4x4 matrix")
        transforms.append(array)
    return transforms


def paper_placed_clouds(folder: Path, placed: list[np.ndarray], path: Path) -> list[np.ndarray]:
    """Ground truth annotated the paper's way (no 4x4): each placed object mask on ``robot_end`` lifted with
    ``robot_end_depth.png`` and the robot intrinsics."""
    from slerp.geometry import lift_mask

    depth_path = folder / "robot_end_depth.png"
    if not depth_path.is_file():
        raise UserError(f"{path}: field transforms is absent, so {depth_path} (the robot view with the object placed) is needed")
    depth = read_depth(depth_path, placed[0].shape, "robot_end image")
    robot = parse_intrinsics(folder / "intrinsics.json")["robot"]
    return [lift_mask(mask, depth, robot) for mask in placed]
