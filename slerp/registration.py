"""Rigid transforms between two RGB-D views of one rigid thing, from its lifted masks.

A thing standing on the table (a box, the tray) gets a frame in each view: the origin on the
centre of its top face (the minimum-area rectangle of the top-face points projected onto the
table plane), z along the table normal, x along the rectangle's long side. The transform between
the views is ``F_b · Rz(k·90°) · F_a⁻¹`` for each turn k the rectangle allows (two for an oblong,
four for a square); every hypothesis, and any other one (a keypoint fit), is scored by carrying the
source pixels into the target view: how many land in the target mask, agree with its depth and
look alike there (normalised cross-correlation of grey values, which ignores gain and offset).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from slerp.geometry import apply_transform, make_transform, project_points, rotation_z
from slerp.tabletop import Tabletop, plane_basis

TOP_FACE_M = 0.006  # points within this of a thing's top height belong to its top face
SQUARE_RATIO = 0.85  # a rectangle whose sides differ less than this ratio may be turned by 90 degrees


@dataclass
class View:
    """One RGB-D view analysed: its image (RGB uint8) and its tabletop."""

    image: np.ndarray
    gray: np.ndarray  # float32 (H, W)
    balanced: np.ndarray  # RGB uint8, grey-world white balance (a white-balance change cancels)
    tabletop: Tabletop
    chroma: np.ndarray  # float32 (H, W, 2): CIE a*, b* of the balanced image (colour apart from brightness)


def gray_world(image: np.ndarray) -> np.ndarray:
    """RGB uint8 with each channel scaled to the image's mean grey."""
    means = image.reshape(-1, 3).astype(np.float32).mean(axis=0) + 1e-3
    return np.clip(image.astype(np.float32) * (means.mean() / means), 0, 255).astype(np.uint8)


def make_view(image: np.ndarray, tabletop: Tabletop) -> View:
    balanced = gray_world(image)
    chroma = cv2.cvtColor(balanced, cv2.COLOR_RGB2LAB)[..., 1:].astype(np.float32)
    return View(image, cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32), balanced, tabletop, chroma)


def ncc(a: np.ndarray, b: np.ndarray) -> float:
    """Normalised cross-correlation of two equally long value arrays (0 when either is flat)."""
    a, b = a - a.mean(), b - b.mean()
    denominator = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum()) / denominator if denominator > 1e-6 else 0.0


@dataclass
class ThingFrame:
    frame: np.ndarray  # (4, 4) thing -> camera
    sides_m: tuple[float, float]  # long, short side of the top face
    top_m: float  # height of the top face above the table


def thing_frame(tabletop: Tabletop, mask: np.ndarray, top_m: float | None = None) -> ThingFrame | None:
    """The frame of the thing under ``mask`` (see the module docstring); None when too few points."""
    heights = tabletop.height[mask & tabletop.valid]
    if heights.size < 12:
        return None
    top = float(np.percentile(heights, 95)) if top_m is None else top_m
    face = mask & tabletop.valid & (np.abs(tabletop.height - top) < TOP_FACE_M + 0.01 * top)
    if face.sum() < 12:
        face = mask & tabletop.valid
    basis = plane_basis(tabletop.plane.normal)
    coords = tabletop.points[face].astype(np.float64) @ basis.T
    (cx, cy), (w, h), angle = cv2.minAreaRect(coords.astype(np.float32))
    theta = np.deg2rad(angle)
    if h > w:
        theta += np.pi / 2
        w, h = h, w
    normal = tabletop.plane.normal
    x_axis = np.cos(theta) * basis[0] + np.sin(theta) * basis[1]
    y_axis = np.cross(normal, x_axis)
    origin = cx * basis[0] + cy * basis[1] + (top - tabletop.plane.offset) * normal
    return ThingFrame(make_transform(np.stack([x_axis, y_axis, normal], axis=1), origin), (float(w), float(h)), top)


def frame_hypotheses(source: ThingFrame, target: ThingFrame) -> list[np.ndarray]:
    """``F_t · Rz(k·90°) · F_s⁻¹`` for the turns the source rectangle allows."""
    long_side, short_side = source.sides_m
    square = long_side > 0 and short_side / long_side > SQUARE_RATIO
    turns = (0, 1, 2, 3) if square else (0, 2)
    inverse = np.linalg.inv(source.frame)
    return [target.frame @ make_transform(rotation_z(k * np.pi / 2), np.zeros(3)) @ inverse for k in turns]


def sample_pixels(mask: np.ndarray, valid: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows, cols of at most ``count`` evenly strided pixels of ``mask & valid``."""
    rows, cols = np.nonzero(mask & valid)
    if len(rows) > count:
        keep = np.linspace(0, len(rows) - 1, count).astype(np.int64)
        rows, cols = rows[keep], cols[keep]
    return rows, cols


def transform_score(transform: np.ndarray, source: View, source_mask: np.ndarray, target: View, target_mask: np.ndarray,
                    samples: int = 1500, depth_tolerance_m: float = 0.012) -> float:
    """In [-1, 3]: share of carried source pixels inside the target mask + share agreeing with the
    target depth (or hidden behind it) + the mean NCC of their grey values and of their chroma (a*, b*)."""
    rows, cols = sample_pixels(source_mask, source.tabletop.valid, samples)
    if len(rows) < 10:
        return -1.0
    moved = apply_transform(transform, source.tabletop.points[rows, cols].astype(np.float64))
    pixels, in_front = project_points(moved, target.tabletop.intrinsics)
    u = np.rint(pixels[:, 0]).astype(np.int64)
    v = np.rint(pixels[:, 1]).astype(np.int64)
    h, w = target_mask.shape
    inside_image = in_front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if inside_image.sum() < 10:
        return -1.0
    u, v, moved = u[inside_image], v[inside_image], moved[inside_image]
    n = len(rows)
    in_mask = float(target_mask[v, u].sum()) / n
    seen_depth = target.tabletop.depth[v, u]
    agree = float((moved[:, 2] > seen_depth - depth_tolerance_m).sum()) / n  # on the surface or hidden behind it
    rows, cols = rows[inside_image], cols[inside_image]
    grey = ncc(source.gray[rows, cols], target.gray[v, u])
    colour = ncc(source.chroma[rows, cols].ravel(), target.chroma[v, u].ravel())  # tells apart colours of equal brightness
    return in_mask + agree + 0.5 * (grey + colour)


def rank_hypotheses(hypotheses: list[np.ndarray], names: list[str], source: View, source_mask: np.ndarray, target: View,
                    target_mask: np.ndarray) -> list[tuple[float, np.ndarray, str]]:
    """(score, transform, name) of every hypothesis, best first."""
    ranked = [(transform_score(t, source, source_mask, target, target_mask), t, n) for t, n in zip(hypotheses, names, strict=True)]
    return sorted(ranked, key=lambda r: -r[0])


def register_thing(source: View, source_mask: np.ndarray, target: View, target_mask: np.ndarray,
                   extra: list[np.ndarray] | None = None, tops_m: tuple[float, float] | None = None,
                   ranked: bool = False) -> Any:
    """The transform carrying the thing under ``source_mask`` onto the one under ``target_mask``:
    the best of the frame hypotheses and ``extra`` (e.g. a keypoint fit). ``tops_m``: the top-face
    heights in both views when known (the tray's: boxes standing in it are higher). Returns
    (T, score, which), (None, -inf, "none") without hypotheses, or with ``ranked`` every (score, T, which) best first."""
    frame_s = thing_frame(source.tabletop, source_mask, None if tops_m is None else tops_m[0])
    frame_t = thing_frame(target.tabletop, target_mask, None if tops_m is None else tops_m[1])
    hypotheses: list[np.ndarray] = []
    names: list[str] = []
    if frame_s is not None and frame_t is not None:
        for k, transform in enumerate(frame_hypotheses(frame_s, frame_t)):
            hypotheses.append(transform)
            names.append(f"frames turn {k}")
    for transform in extra or []:
        hypotheses.append(transform)
        names.append("keypoints")
    order = rank_hypotheses(hypotheses, names, source, source_mask, target, target_mask)
    if ranked:
        return order
    if not order:
        return None, -np.inf, "none"
    score, transform, name = order[0]
    return transform, score, name
