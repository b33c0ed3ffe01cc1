"""Inference inputs for robot code and the ``slotnet predict`` CLI: a start/end pair from files or a video.

Devices and dtypes are parsed by :mod:`slotnet.devices`, overlays drawn by :mod:`slotnet.sheet`.
"""
from __future__ import annotations

from pathlib import Path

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
