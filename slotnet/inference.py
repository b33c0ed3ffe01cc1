"""Inference inputs for robot code and the ``slotnet predict`` CLI: a start/end pair from files or a video.

Devices and dtypes are parsed by :mod:`slotnet.devices`, overlays drawn by :mod:`slotnet.sheet`.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from slotnet.errors import UserError
from slotnet.imageio import read_image


def read_pair(start_path: str | Path, end_path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read start and end RGB uint8 (H,W,3); :class:`UserError` if unreadable or of different sizes."""
    start, end = read_image(start_path), read_image(end_path)
    if start.shape != end.shape:
        raise UserError(f"{end_path}: end image is {end.shape[1]}x{end.shape[0]} "
                        f"but start image {start_path} is {start.shape[1]}x{start.shape[0]}")
    return start, end


def read_video_pair(path: str | Path, start_frame: int = 0, end_frame: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Frames ``start_frame`` and ``end_frame`` of a video as RGB uint8 (H,W,3); negative = from the end.

    Frames are decoded sequentially with cv2 (seeking is unreliable for some codecs).
    """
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
            frames.append(frame)
    finally:
        capture.release()
    if not frames:
        raise UserError(f"video {path}: no decodable frames")
    picked = []
    for flag, index in (("--start-frame", start_frame), ("--end-frame", end_frame)):
        position = index if index >= 0 else len(frames) + index
        if not 0 <= position < len(frames):
            raise UserError(f"video {path}: {flag} {index} is out of range (the video has {len(frames)} frames)")
        picked.append(cv2.cvtColor(frames[position], cv2.COLOR_BGR2RGB))
    return picked[0], picked[1]
