"""The human RGB-D video: which frames are the demonstration's start and end, and when the object moved.

Consecutive frames are compared at quarter resolution: a pixel moved when its depth changed by more
than ``video.depth_change_m`` (after a 5x5 median, holes filled) or its grey value by more than
``video.gray_change``, opened with a 3x3 square. A transition moves when more than
``video.moving_share`` of the pixels moved. The start frame is the first frame of the still run that
opens the video (frame 0, before the hand enters; when the video opens moving, the first frame of its
first still run), the end frame the first frame of the still run that ends the video (the hand has
left). The start and end depths are the medians over up to ``video.still_frames`` frames of their
still runs (less sensor noise, fewer holes). Between them, the object's start place and the slot are
followed: the frame where the start place first changes (the object leaves) and the frame after
which the end-object region no longer changes (it arrived).

The video is reduced once while it is read (:class:`VideoFrames`): quarter-resolution grey frames and
filtered depths for the motion tests, and the RGB frames at half resolution for a tracker
(:mod:`slerp.track`); the full-resolution frames are not kept past the start and end frames.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from slotnet.errors import UserError


@dataclass
class VideoFrames:
    """The video as the later stages read it (see the module docstring)."""

    grays: list[np.ndarray]  # float32 (H/4, W/4)
    depths: list[np.ndarray]  # float32 (H/4, W/4) metres, 5x5 median, 0 where the sensor gave none
    rgb: list[np.ndarray]  # uint8 (H/2, W/2, 3)
    shape: tuple[int, int]  # (H, W) of the full frames


@dataclass
class VideoChoice:
    start_frame: int
    end_frame: int
    frames: int
    moving: list[bool]  # per transition k -> k+1
    start_depth: np.ndarray
    end_depth: np.ndarray
    video: VideoFrames | None = None


def small(array: np.ndarray, interpolation: int = cv2.INTER_AREA, factor: int = 4) -> np.ndarray:
    return cv2.resize(array, (max(1, array.shape[1] // factor), max(1, array.shape[0] // factor)), interpolation=interpolation)


def small_frames(frames: list[np.ndarray], depths: list[np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Quarter-resolution grey frames and filtered depths (0 where the sensor gave none: holes differ per frame)."""
    from slerp.tabletop import smooth_depth

    grays = [small(cv2.cvtColor(f, cv2.COLOR_RGB2GRAY).astype(np.float32)) for f in frames]
    out = []
    for depth in depths:
        nearest = small(depth.astype(np.float32), cv2.INTER_NEAREST)
        out.append(np.where(nearest > 0, smooth_depth(nearest), 0).astype(np.float32))
    return grays, out


def reduce_video(frames: list[np.ndarray], depths: list[np.ndarray]) -> VideoFrames:
    """The :class:`VideoFrames` of a video (each frame reduced once)."""
    grays, small_depths = small_frames(frames, depths)
    rgb = [small(f, factor=2) for f in frames]
    return VideoFrames(grays, small_depths, rgb, tuple(frames[0].shape[:2]))  # type: ignore[arg-type]


def moved_pixels(gray_a: np.ndarray, gray_b: np.ndarray, depth_a: np.ndarray, depth_b: np.ndarray, cfg: Any) -> np.ndarray:
    """bool: pixels whose depth (where both frames have one) or grey value changed, opened with a 3x3
    square (sensor noise moves single pixels, a hand or an object moves blobs)."""
    both = (depth_a > 0) & (depth_b > 0)
    moved = (both & (np.abs(depth_a - depth_b) > float(cfg.video.depth_change_m))) | (
        np.abs(gray_a - gray_b) > float(cfg.video.gray_change))
    return cv2.morphologyEx(moved.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0


def still_median(depths: list[np.ndarray], indices: range) -> np.ndarray:
    """Median depth over ``indices`` ignoring 0 (no depth) where another frame has one."""
    stack = np.stack([depths[i] for i in indices]).astype(np.float32)
    stack[stack <= 0] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN pixels: no frame has a depth there
        median = np.nanmedian(stack, axis=0)
    return np.nan_to_num(median, nan=0.0).astype(np.float32)


def choose_frames(frames: list[np.ndarray], depths: list[np.ndarray], cfg: Any, video: str) -> VideoChoice:
    """The start and end frames (see the module docstring); UserError for a video with no still end."""
    if len(frames) < 2:
        raise UserError(f"video {video}: a single frame (a demonstration needs a start and an end)")
    reduced = reduce_video(frames, depths)
    grays, small_depths = reduced.grays, reduced.depths
    share = float(cfg.video.moving_share)
    moving = [float(moved_pixels(grays[k], grays[k + 1], small_depths[k], small_depths[k + 1], cfg).mean()) > share
              for k in range(len(frames) - 1)]
    if moving[-1]:
        raise UserError(f"video {video}: no still end (the last frames still move: the hand has not left)")
    if not any(moving):
        raise UserError(f"video {video}: nothing moves in the video (no demonstration)")
    end = len(moving)
    while end > 0 and not moving[end - 1]:
        end -= 1
    first_motion = moving.index(True)
    start = 0
    if first_motion == 0:  # the video opens moving: the first frame of the first still run
        start = next(k for k in range(len(moving)) if not moving[k])
        first_motion = next((k for k in range(start, len(moving)) if moving[k]), start)
    keep = int(cfg.video.still_frames)
    start_depth = still_median(depths, range(start, max(start + 1, min(first_motion + 1, start + keep))))
    end_depth = still_median(depths, range(end, min(len(frames), end + keep)))
    return VideoChoice(start, end, len(frames), moving, start_depth, end_depth, reduced)


def follow_object(grays: list[np.ndarray], small_depths: list[np.ndarray], choice: VideoChoice, start_object: np.ndarray,
                  end_object: np.ndarray, cfg: Any) -> dict[str, Any]:
    """When the start place first changed (left) and when the end-object region last changed (arrived);
    ``grays`` / ``small_depths`` are the video's quarter-resolution frames (:class:`VideoFrames`)."""
    regions = {name: small(mask.astype(np.float32)) > 0.5 for name, mask in (("left", start_object), ("arrived", end_object))}
    first = choice.start_frame
    changes: dict[str, list[float]] = {name: [] for name in regions}
    for k in range(first, choice.end_frame + 1):
        moved = moved_pixels(grays[first], grays[k], small_depths[first], small_depths[k], cfg)
        for name, region in regions.items():
            changes[name].append(float(moved[region].mean()) if region.any() else 0.0)
    left = next((first + k for k, c in enumerate(changes["left"]) if c > 0.5), None)
    settled = np.abs(np.diff(np.array(changes["arrived"]))) > 0.05 if len(changes["arrived"]) > 1 else np.zeros(0, bool)
    arrived = first + int(np.flatnonzero(settled)[-1]) + 1 if settled.any() else None
    consistent = left is not None and arrived is not None and left <= arrived
    return {"left_frame": left, "arrived_frame": arrived, "consistent": bool(consistent)}
