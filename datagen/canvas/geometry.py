"""Canvas geometry: the crop -> canvas affine, its sampling, and the ROI warps.

The start crop, the end crop, the foreground alpha, the slot mask and the pick-object mask all get
the SAME 2x3 affine (crop pixel -> canvas pixel). Images are warped bilinear (the crop's edge replicated,
so there is no dark fringe under the alpha edge), alpha bilinear (zero border), masks nearest
(zero border), so a mask stays exactly binary. Only the region of interest (ROI: the canvas
bounding box of the placed crop) is ever warped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import cv2
import numpy as np

from datagen.canvas.settings import PlacementSettings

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
    fill: float | None = None  # canvas.fill mode: the placement object's bounding-box share of the canvas area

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
            **({} if self.fill is None else {"fill": round(self.fill, 6)}),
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
    x0, x1 = (max(0, min(canvas_size, v)) for v in (x0, x1))
    y0, y1 = (max(0, min(canvas_size, v)) for v in (y0, y1))
    return x0, y0, x1, y1


def sample_transform(crop_size: tuple[int, int], placement: PlacementSettings, rng: np.random.Generator,
                     object_box: Roi | None = None) -> CanvasTransform:
    """Random size, rotation (+-``canvas.rotation_deg``) and centre of the crop on the canvas.

    Size: with ``canvas.fill`` [lo, hi] and ``object_box`` (the placement object's crop bbox x0, y0,
    x1, y1: where the foreground alpha is), the object's bounding box covers a share of the canvas
    area drawn from [lo, hi] (capped so the turned box fits inside the margins), and the OBJECT stays
    ``canvas.margin`` inside the canvas; the crop around it may leave the frame. Otherwise the
    crop's long side is a ``canvas.scale`` share of the canvas side and the whole rotated crop stays
    inside the margins (centred when it cannot)."""
    size = placement.size
    if placement.fill is not None and object_box is not None:
        return _sample_fill_transform(crop_size, placement, rng, object_box, placement.fill)
    lo, hi = placement.scale
    scale = float(rng.uniform(lo, hi)) if hi > lo else lo
    h, w = crop_size
    factor = scale * size / max(h, w)
    max_rot = placement.rotation_deg
    rotation = float(rng.uniform(-max_rot, max_rot)) if max_rot > 0 else 0.0
    theta = math.radians(rotation)
    half_x = factor * (abs(math.cos(theta)) * w + abs(math.sin(theta)) * h) / 2.0
    half_y = factor * (abs(math.sin(theta)) * w + abs(math.cos(theta)) * h) / 2.0
    margin = placement.margin * size
    centre = []
    for half in (half_x, half_y):
        low, high = margin + half - 0.5, size - 0.5 - margin - half
        centre.append(float(rng.uniform(low, high)) if high > low else (size - 1) / 2.0)
    center = (centre[0], centre[1])
    return CanvasTransform(size, (h, w), scale, factor, rotation, center, affine_matrix((h, w), factor, rotation, center))


def _sample_fill_transform(crop_size: tuple[int, int], placement: PlacementSettings, rng: np.random.Generator,
                           object_box: Roi, fill_range: tuple[float, float]) -> CanvasTransform:
    """``canvas.fill`` mode of :func:`sample_transform`."""
    size = placement.size
    h, w = crop_size
    ox0, oy0, ox1, oy1 = object_box
    ow, oh = max(1, ox1 - ox0), max(1, oy1 - oy0)
    lo, hi = fill_range
    fill = float(rng.uniform(lo, hi)) if hi > lo else lo
    max_rot = placement.rotation_deg
    rotation = float(rng.uniform(-max_rot, max_rot)) if max_rot > 0 else 0.0
    theta = math.radians(rotation)
    c, s = abs(math.cos(theta)), abs(math.sin(theta))
    factor = math.sqrt(fill * size * size / (ow * oh))
    margin = placement.margin * size
    room = size - 2.0 * margin
    # the turned object box must fit inside the margins: shrink (a large fill of a long object)
    widest = max(c * ow + s * oh, s * ow + c * oh)
    factor = min(factor, room / widest)
    half_x, half_y = factor * (c * ow + s * oh) / 2.0, factor * (s * ow + c * oh) / 2.0
    object_centre = []
    for half in (half_x, half_y):
        low, high = margin + half - 0.5, size - 0.5 - margin - half
        object_centre.append(float(rng.uniform(low, high)) if high > low else (size - 1) / 2.0)
    # the affine moves the CROP centre: place it so that the object centre lands where drawn
    linear = affine_matrix((h, w), factor, rotation, (0.0, 0.0))[:, :2]
    offset = np.array([(ox0 + ox1 - 1) / 2.0 - (w - 1) / 2.0, (oy0 + oy1 - 1) / 2.0 - (h - 1) / 2.0])
    crop_centre = np.asarray(object_centre) - linear @ offset
    center = (float(crop_centre[0]), float(crop_centre[1]))
    return CanvasTransform(size, (h, w), factor * max(h, w) / size, factor, rotation, center,
                           affine_matrix((h, w), factor, rotation, center), fill=factor * factor * ow * oh / (size * size))


def object_box(alpha: np.ndarray) -> Roi:
    """(x0, y0, x1, y1) exclusive bbox of ``alpha`` > 0 in crop pixels (the whole crop when empty)."""
    bx, by, bw, bh = cv2.boundingRect((alpha > 0).view(np.uint8))
    if bw == 0 or bh == 0:
        return 0, 0, alpha.shape[1], alpha.shape[0]
    return bx, by, bx + bw, by + bh


def roi_matrix(matrix: np.ndarray, roi: Roi) -> np.ndarray:
    """The affine that writes into the ROI's own pixel grid (canvas origin moved to the ROI corner)."""
    shifted = matrix.copy()
    shifted[0, 2] -= roi[0]
    shifted[1, 2] -= roi[1]
    return shifted


def _dsize(roi: Roi) -> tuple[int, int]:
    return roi[2] - roi[0], roi[3] - roi[1]


def warp_image(image: np.ndarray, matrix: np.ndarray, roi: Roi) -> np.ndarray:
    """RGB uint8 crop (h, w, 3) -> (roi_h, roi_w, 3), bilinear; the crop's edge is replicated one
    pixel out and 0 lies beyond: every pixel the warped alpha (zero border) gives a weight is the
    one a replicated border gives, and elsewhere the pixel is never read (alpha 0).

    Why not ``BORDER_REPLICATE``: OpenCV samples every destination pixel near or past the crop's
    edge (a turned crop's ROI has four such corners) one by one with it; a constant border takes
    its fast path: 2-4x faster on a turned 1024² placement."""
    padded = cv2.copyMakeBorder(image, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    # OpenCV's own inverse of the alpha's matrix, moved one pixel: crop pixel (x, y) is padded (x + 1, y + 1)
    inverse = cv2.invertAffineTransform(roi_matrix(matrix, roi))
    inverse[:, 2] += 1.0
    return cv2.warpAffine(padded, inverse, _dsize(roi), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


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
    out = cv2.warpAffine(
        stack, roi_matrix(matrix, roi), _dsize(roi), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0
    )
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


def dilated_full_mask(patch: np.ndarray, roi: Roi, canvas_size: int, grow: int) -> np.ndarray:
    """bool ROI patch -> bool (S, S) canvas mask dilated by a (2 grow + 1)² square: the same pixels as
    ``cv2.dilate`` of the whole :func:`full_mask`, computed over the ROI grown by ``grow`` only
    (nothing outside it is within reach of the patch; the frame's edges stay where they were)."""
    out = np.zeros((canvas_size, canvas_size), dtype=bool)
    x0, y0 = max(0, roi[0] - grow), max(0, roi[1] - grow)
    x1, y1 = min(canvas_size, roi[2] + grow), min(canvas_size, roi[3] + grow)
    window = out[y0:y1, x0:x1]
    window[roi[1] - y0:roi[3] - y0, roi[0] - x0:roi[2] - x0] = patch
    kernel = np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)
    out[y0:y1, x0:x1] = cv2.dilate(np.ascontiguousarray(window).view(np.uint8), kernel).view(bool)
    return out


def blend(foreground: np.ndarray, background: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``foreground * alpha + background * (1 - alpha)``, rounded: uint8 (h, w, 3) x2 + float32 (h, w)
    -> uint8, or float32 (h, w, 3) x2 -> float32. Exactly ``foreground`` where alpha is 1 and
    ``background`` where it is 0, within one grey level of ``cv2.blendLinear`` elsewhere.

    uint8: in 8-bit fixed point, ``foreground * a / 255 + background * (255 - a) / 255`` with ``a`` the
    alpha in 1/255 steps (uint8 multiplies, a saturating add): 1.1-1.3x faster than the float path below
    on a 256²-700² region in a build's steady state, 4-6x where a fresh float32 frame page-faults
    (``benchmarks/image_ops_speed.py``); the composite stage 0.84 -> 0.67 ms a triplet. float32:
    ``background + (foreground - background) * alpha`` in three cv2 passes, half the time of
    ``cv2.blendLinear`` (which divides every pixel by its weights' sum)."""
    alpha = alpha.astype(np.float32, copy=False)
    if foreground.dtype == np.uint8 and background.dtype == np.uint8:
        weight = cv2.convertScaleAbs(alpha, alpha=255.0)  # alpha in [0, 1]: rounded and saturated to 0..255
        weight = cv2.merge([weight, weight, weight])
        ahead = cv2.multiply(foreground, weight, scale=1.0 / 255.0)
        behind = cv2.multiply(background, cv2.bitwise_not(weight), scale=1.0 / 255.0)  # 255 - a
        return cv2.add(ahead, behind)
    diff = cv2.subtract(foreground, background, dtype=cv2.CV_32F)
    cv2.multiply(diff, cv2.merge([alpha, alpha, alpha]), dst=diff)
    return cv2.add(diff, background, dtype=cv2.CV_32F)


def sub_roi(roi: Roi, mask_patch: np.ndarray, pad: int = 1) -> Roi | None:
    """Canvas ROI of the True pixels of a ROI-sized mask patch (``None`` when it is empty)."""
    bx, by, bw, bh = cv2.boundingRect(np.ascontiguousarray(mask_patch).view(np.uint8))  # 50x faster than nonzero
    if bw == 0 or bh == 0:
        return None
    h, w = mask_patch.shape
    x0, x1 = max(0, bx - pad), min(w, bx + bw + pad)
    y0, y1 = max(0, by - pad), min(h, by + bh + pad)
    return roi[0] + x0, roi[1] + y0, roi[0] + x1, roi[1] + y1
