"""Canvas stage: place the object-centric crop on a ``canvas.size``² canvas with one affine transform.

The start crop, the end crop, the foreground alpha, the slot mask and the pick-object mask all get
the SAME 2x3 affine (crop pixel -> canvas pixel). Images are warped bilinear (replicated border,
so there is no dark fringe under the alpha edge), alpha bilinear (zero border), masks nearest
(zero border), so a mask stays exactly binary.

Only the region of interest (ROI: the canvas bounding box of the placed crop) is ever warped; the
rest of the canvas is background. Every transform parameter is kept in :class:`CanvasTransform`
and written to the sample json.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import cv2
import numpy as np

from datagen.seeding import unit_seed

Roi = tuple[int, int, int, int]  # x0, y0, x1, y1 (x1, y1 exclusive)


@dataclass(frozen=True)
class CanvasTransform:
    """Crop -> canvas affine and the parameters it was built from.

    ``matrix`` (2, 3) maps crop pixel centres (x, y) to canvas pixel centres, the OpenCV convention:
    ``rotation_deg`` > 0 turns the crop counter-clockwise on screen.
    """

    canvas_size: int
    crop_size: tuple[int, int]  # (height, width) of the object-centric crop
    scale: float  # placed crop long side / canvas side
    factor: float  # pixel scale factor crop -> canvas
    rotation_deg: float
    center: tuple[float, float]  # canvas (x, y) of the crop centre
    matrix: np.ndarray  # (2, 3) float64

    @property
    def roi(self) -> Roi:
        """Canvas bounding box of the placed crop (1 px padding for bilinear), clipped to the canvas."""
        h, w = self.crop_size
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
        return bbox_roi(transform_points(self.matrix, corners), self.canvas_size, pad=1)

    def to_dict(self) -> dict[str, Any]:
        return {
            "canvas_size": self.canvas_size,
            "crop_height": self.crop_size[0],
            "crop_width": self.crop_size[1],
            "scale": round(self.scale, 8),
            "factor": round(self.factor, 8),
            "rotation_deg": round(self.rotation_deg, 8),
            "center_x": round(self.center[0], 6),
            "center_y": round(self.center[1], 6),
            "matrix": [[round(float(v), 10) for v in row] for row in self.matrix],
            "roi": list(self.roi),
        }


def affine_matrix(crop_size: tuple[int, int], factor: float, rotation_deg: float, center: tuple[float, float]) -> np.ndarray:
    """(2, 3) affine: rotate by ``rotation_deg`` and scale by ``factor`` about the crop centre, then
    move the crop centre to canvas point ``center`` (x, y)."""
    h, w = crop_size
    theta = math.radians(rotation_deg)
    alpha, beta = factor * math.cos(theta), factor * math.sin(theta)
    linear = np.array([[alpha, beta], [-beta, alpha]])
    crop_center = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    shift = np.asarray(center, dtype=np.float64) - linear @ crop_center
    return np.hstack([linear, shift[:, None]])


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (2, 3) affine to (N, 2) points (x, y)."""
    pts = np.asarray(points, dtype=np.float64)
    return pts @ matrix[:, :2].T + matrix[:, 2]


def bbox_roi(points: np.ndarray, canvas_size: int, pad: int = 1) -> Roi:
    """Integer pixel bbox (exclusive end) of canvas points, padded and clipped to the canvas."""
    x0 = int(math.floor(points[:, 0].min() + 0.5)) - pad
    y0 = int(math.floor(points[:, 1].min() + 0.5)) - pad
    x1 = int(math.ceil(points[:, 0].max() + 0.5)) + pad
    y1 = int(math.ceil(points[:, 1].max() + 0.5)) + pad
    clip = lambda v: max(0, min(canvas_size, v))  # noqa: E731
    return clip(x0), clip(y0), clip(x1), clip(y1)


def sample_transform(crop_size: tuple[int, int], canvas_cfg: Mapping[str, Any], rng: np.random.Generator) -> CanvasTransform:
    """Random scale (``canvas.scale`` range), rotation (+-``canvas.rotation_deg``) and centre such that
    the rotated crop stays ``canvas.margin`` inside the canvas (centred when it cannot)."""
    size = int(canvas_cfg["size"])
    lo, hi = (float(v) for v in canvas_cfg["scale"])
    scale = float(rng.uniform(lo, hi)) if hi > lo else lo
    h, w = crop_size
    factor = scale * size / max(h, w)
    max_rot = float(canvas_cfg["rotation_deg"])
    rotation = float(rng.uniform(-max_rot, max_rot)) if max_rot > 0 else 0.0
    theta = math.radians(rotation)
    half_x = factor * (abs(math.cos(theta)) * w + abs(math.sin(theta)) * h) / 2.0
    half_y = factor * (abs(math.sin(theta)) * w + abs(math.cos(theta)) * h) / 2.0
    margin = float(canvas_cfg["margin"]) * size
    centre = []
    for half in (half_x, half_y):
        low, high = margin + half - 0.5, size - 0.5 - margin - half
        centre.append(float(rng.uniform(low, high)) if high > low else (size - 1) / 2.0)
    center = (centre[0], centre[1])
    return CanvasTransform(size, (h, w), scale, factor, rotation, center, affine_matrix((h, w), factor, rotation, center))


def roi_matrix(matrix: np.ndarray, roi: Roi) -> np.ndarray:
    """The affine that writes into the ROI's own pixel grid (canvas origin moved to the ROI corner)."""
    shifted = matrix.copy()
    shifted[0, 2] -= roi[0]
    shifted[1, 2] -= roi[1]
    return shifted


def _dsize(roi: Roi) -> tuple[int, int]:
    return roi[2] - roi[0], roi[3] - roi[1]


def warp_image(image: np.ndarray, matrix: np.ndarray, roi: Roi) -> np.ndarray:
    """RGB uint8 crop (h, w, 3) -> (roi_h, roi_w, 3), bilinear, replicated border."""
    return cv2.warpAffine(image, roi_matrix(matrix, roi), _dsize(roi), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def warp_alpha(alpha: np.ndarray, matrix: np.ndarray, roi: Roi) -> np.ndarray:
    """float32 alpha (h, w) in [0, 1] -> (roi_h, roi_w), bilinear, zero outside the crop."""
    return cv2.warpAffine(
        alpha.astype(np.float32, copy=False), roi_matrix(matrix, roi), _dsize(roi),
        flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0,
    )


def stack_masks(masks: Sequence[np.ndarray]) -> np.ndarray:
    """1 to 4 bool masks (h, w) -> one uint8 (h, w, C) array for :func:`warp_mask_stack` (C = 1, 3 or 4)."""
    if not 1 <= len(masks) <= 4:
        raise ValueError("stack_masks takes 1 to 4 masks")
    channels = [m.view(np.uint8) if m.dtype == bool else (m > 0).view(np.uint8) for m in masks]
    if len(channels) == 2:  # cv2 warps 1, 3 or 4 channels; pad 2 -> 3
        channels.append(np.zeros_like(channels[0]))
    return np.ascontiguousarray(np.stack(channels, axis=-1))


def warp_mask_stack(stack: np.ndarray, count: int, matrix: np.ndarray, roi: Roi) -> list[np.ndarray]:
    """Warp a :func:`stack_masks` array (nearest, zero border) -> ``count`` bool (roi_h, roi_w) masks."""
    out = cv2.warpAffine(stack, roi_matrix(matrix, roi), _dsize(roi), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if out.ndim == 2:
        out = out[..., None]
    return [out[..., i].view(bool) for i in range(count)]


def warp_masks(masks: Sequence[np.ndarray], matrix: np.ndarray, roi: Roi) -> list[np.ndarray]:
    """Up to 4 bool masks (h, w) -> bool (roi_h, roi_w) each, nearest neighbour, in ONE warp call."""
    return warp_mask_stack(stack_masks(masks), len(masks), matrix, roi)


def paste_roi(canvas: np.ndarray, patch: np.ndarray, roi: Roi) -> np.ndarray:
    """Write ``patch`` into ``canvas`` at ``roi`` (in place) and return the canvas."""
    canvas[roi[1]:roi[3], roi[0]:roi[2]] = patch
    return canvas


def full_mask(patch: np.ndarray, roi: Roi, canvas_size: int) -> np.ndarray:
    """bool ROI patch -> bool (S, S) canvas mask."""
    out = np.zeros((canvas_size, canvas_size), dtype=bool)
    return paste_roi(out, patch, roi)


def blend(foreground: np.ndarray, background: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``foreground * alpha + background * (1 - alpha)``, rounded: uint8 (h, w, 3) x2 + float32 (h, w)."""
    alpha = alpha.astype(np.float32, copy=False)
    return cv2.blendLinear(foreground, background, alpha, 1.0 - alpha)


def sub_roi(roi: Roi, mask_patch: np.ndarray, pad: int = 1) -> Roi | None:
    """Canvas ROI of the True pixels of a ROI-sized mask patch (``None`` when it is empty)."""
    bx, by, bw, bh = cv2.boundingRect(np.ascontiguousarray(mask_patch).view(np.uint8))  # 50x faster than nonzero
    if bw == 0 or bh == 0:
        return None
    h, w = mask_patch.shape
    x0, x1 = max(0, bx - pad), min(w, bx + bw + pad)
    y0, y1 = max(0, by - pad), min(h, by + bh + pad)
    return roi[0] + x0, roi[1] + y0, roi[0] + x1, roi[1] + y1


def place_object_elsewhere(
    start: np.ndarray,
    end_crop: np.ndarray,
    object_mask: np.ndarray,
    transform: CanvasTransform,
    seed: int,
) -> dict[str, Any]:
    """``canvas.pick_object_in_start``: paste the pick object (cut from the END crop with its mask) on
    the table away from the placed crop, in place on ``start`` (S, S, 3). Returns what was done."""
    rng = np.random.default_rng(unit_seed(seed, "pick_object_in_start"))
    ys, xs = np.nonzero(object_mask)
    if ys.size == 0:
        return {"placed": False, "why": "empty object mask"}
    y0, y1, x0, x1 = int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1
    patch = np.ascontiguousarray(end_crop[y0:y1, x0:x1])
    patch_alpha = cv2.GaussianBlur(object_mask[y0:y1, x0:x1].astype(np.float32), (3, 3), 0)
    size = transform.canvas_size
    crop_roi = transform.roi
    rotation = float(rng.uniform(-180.0, 180.0))
    for attempt in range(32):
        center = (float(rng.uniform(0, size - 1)), float(rng.uniform(0, size - 1)))
        matrix = affine_matrix(patch.shape[:2], transform.factor, rotation, center)
        ph, pw = patch.shape[:2]
        corners = np.array([[-0.5, -0.5], [pw - 0.5, -0.5], [-0.5, ph - 0.5], [pw - 0.5, ph - 0.5]])
        pts = transform_points(matrix, corners)
        inside = pts[:, 0].min() >= 0 and pts[:, 1].min() >= 0 and pts[:, 0].max() < size and pts[:, 1].max() < size
        roi = bbox_roi(pts, size, pad=1)
        overlaps = roi[0] < crop_roi[2] and crop_roi[0] < roi[2] and roi[1] < crop_roi[3] and crop_roi[1] < roi[3]
        if inside and not overlaps and roi[2] > roi[0] and roi[3] > roi[1]:
            warped = warp_image(patch, matrix, roi)
            warped_alpha = warp_alpha(patch_alpha, matrix, roi)
            region = start[roi[1]:roi[3], roi[0]:roi[2]]
            region[...] = blend(warped, region, warped_alpha)
            return {"placed": True, "center_x": round(center[0], 4), "center_y": round(center[1], 4),
                    "rotation_deg": round(rotation, 6), "roi": list(roi), "attempts": attempt + 1}
    return {"placed": False, "why": "no free table area outside the placed crop"}


def photometric_jitter(image: np.ndarray, seed: int) -> tuple[np.ndarray, dict[str, Any]]:
    """``canvas.photometric_jitter``: small brightness gain/offset, Gaussian noise and a JPEG round
    trip (RGB uint8 (S, S, 3) -> same), so start and end differ slightly everywhere."""
    rng = np.random.default_rng(unit_seed(seed, "photometric_jitter"))
    gain = float(rng.uniform(0.94, 1.06))
    offset = float(rng.uniform(-6.0, 6.0))
    noise_sigma = float(rng.uniform(0.0, 2.5))
    quality = int(rng.integers(75, 96))
    out = image.astype(np.float32) * gain + offset
    if noise_sigma > 0:
        out += rng.normal(0.0, noise_sigma, size=out.shape).astype(np.float32)
    out = np.clip(np.rint(out), 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if ok:
        out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    return out, {"gain": round(gain, 6), "offset": round(offset, 6), "noise_sigma": round(noise_sigma, 6), "jpeg_quality": quality}
