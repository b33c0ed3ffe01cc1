"""Reading a video (any container OpenCV decodes) and its per-frame depth folder.

One reader serves ``slotnet predict --video`` (two frames of a clip) and ``slerp place`` (a human
RGB-D video: every frame plus ``human_depth/NNNNNN.png``). Frames are decoded sequentially with cv2
(seeking is unreliable for some codecs). Every problem is one :class:`UserError` naming the file.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from slotnet.errors import UserError


def read_video_frames(path: str | Path, min_frames: int = 1) -> list[np.ndarray]:
    """Every frame of the video as RGB uint8 (H, W, 3); UserError when unreadable or shorter than ``min_frames``."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"video {path} does not exist")
    capture = cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened():
            raise UserError(f"video {path}: cv2 cannot open it")
        frames: list[np.ndarray] = []
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    finally:
        capture.release()
    if not frames:
        raise UserError(f"video {path}: no decodable frames")
    if len(frames) < min_frames:
        raise UserError(f"video {path}: {len(frames)} frame(s), at least {min_frames} needed")
    return frames


def pick_frames(frames: list[np.ndarray], path: str | Path, start_frame: int, end_frame: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames ``start_frame`` and ``end_frame`` (negative = from the end) of decoded ``frames``."""
    picked = []
    for flag, index in (("--start-frame", start_frame), ("--end-frame", end_frame)):
        position = index if index >= 0 else len(frames) + index
        if not 0 <= position < len(frames):
            raise UserError(f"video {path}: {flag} {index} is out of range (the video has {len(frames)} frames)")
        picked.append(frames[position])
    return picked[0], picked[1]


def read_video_pair(path: str | Path, start_frame: int = 0, end_frame: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Frames ``start_frame`` and ``end_frame`` of a video as RGB uint8 (H, W, 3); negative = from the end."""
    return pick_frames(read_video_frames(path), path, start_frame, end_frame)


def read_depth_png(path: Path) -> np.ndarray:
    """A uint16 millimetre PNG -> float32 (H, W) metres (0 = no depth)."""
    data = np.frombuffer(path.read_bytes(), dtype=np.uint8) if path.is_file() else np.zeros(0, np.uint8)
    depth = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if depth is None:
        raise UserError(f"{path}: not a decodable depth image")
    if depth.ndim != 2 or depth.dtype != np.uint16:
        channels = 1 if depth.ndim == 2 else depth.shape[2]
        raise UserError(f"{path}: depth must be a single-channel uint16 PNG in millimetres, got {channels} channel(s) of {depth.dtype}")
    return depth.astype(np.float32) / 1000.0


def read_depth_folder(folder: str | Path, frame_count: int, shape: tuple[int, int], video: str | Path) -> list[np.ndarray]:
    """``folder/*.png`` sorted by name, one per video frame, each float32 (H, W) metres of the frames' size."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"depth folder {folder} does not exist")
    paths = sorted(folder.glob("*.png"))
    if len(paths) != frame_count:
        raise UserError(f"depth folder {folder}: {len(paths)} depth PNGs but video {video} has {frame_count} frames")
    depths = []
    for path in paths:
        depth = read_depth_png(path)
        if depth.shape != tuple(shape):
            raise UserError(f"{path}: depth is {depth.shape[1]}x{depth.shape[0]} but video {video} is {shape[1]}x{shape[0]}")
        depths.append(depth)
    return depths
