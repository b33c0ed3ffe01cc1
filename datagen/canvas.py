"""Canvas stage: place the object-centric crop on a ``canvas.size``² canvas with one affine transform.

The start crop, the end crop, the foreground alpha, the slot mask and the pick-object mask all get
the SAME 2x3 affine (crop pixel -> canvas pixel). Images are warped bilinear (replicated border,
so there is no dark fringe under the alpha edge), alpha bilinear (zero border), masks nearest
(zero border), so a mask stays exactly binary.

Only the region of interest (ROI: the canvas bounding box of the placed crop) is ever warped; the
rest of the canvas is background. Every transform parameter is kept in :class:`CanvasTransform`
and written to the sample json.

:func:`apply_style` then turns the composited START / END pair into one of two styles and adds
what a camera adds (domain randomization; every draw from the unit seed, every choice recorded):

* ``"removal"`` (the paper's synthetic data): START is END with the pick object gone;
* ``"video"`` (a human demonstration): the pick object also lies elsewhere in START: on the free
  table, on the placement object away from the slot, in another slot (END then shows that slot
  empty: the object moved from there) or half out of view at the frame edge (``canvas.video_where``).
  The share is ``canvas.video_fraction``; the per-sample choice is ``derive_fraction(seed, "style")``;
* clutter in BOTH frames: copies of the pick object and smaller copies of the placement object on
  the free table (never over the placed object, so no mask changes);
* the scene's light in BOTH frames alike: a smooth lighting gradient, a soft cast shadow across the
  frame, specular glare, defocus blur;
* the camera, drawn INDEPENDENTLY for START and END (neither is the clean frame): motion blur,
  exposure, white balance, sensor noise and a JPEG round trip (``canvas.photometric_jitter``).

The slot and object masks are never touched here: they stay the exact warps of the source masks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import cv2
import numpy as np

from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.errors import UserError
from slotnet.seeding import derive_fraction, derive_seed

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
    clip = lambda v: max(0, min(canvas_size, v))  # noqa: E731
    return clip(x0), clip(y0), clip(x1), clip(y1)


def sample_transform(crop_size: tuple[int, int], canvas_cfg: Mapping[str, Any], rng: np.random.Generator,
                     object_box: Roi | None = None) -> CanvasTransform:
    """Random size, rotation (+-``canvas.rotation_deg``) and centre of the crop on the canvas.

    Size: with ``canvas.fill`` [lo, hi] and ``object_box`` (the placement object's crop bbox x0, y0,
    x1, y1: where the foreground alpha is), the object's bounding box covers a share of the canvas
    area drawn from [lo, hi] (capped so the turned box fits inside the margins), and the OBJECT stays
    ``canvas.margin`` inside the canvas; the crop around it may leave the frame. Otherwise the
    crop's long side is a ``canvas.scale`` share of the canvas side and the whole rotated crop stays
    inside the margins (centred when it cannot)."""
    size = int(canvas_cfg["size"])
    fill_range = canvas_cfg.get("fill")
    if fill_range is not None and object_box is not None:
        return _sample_fill_transform(crop_size, canvas_cfg, rng, object_box, (float(fill_range[0]), float(fill_range[1])))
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


def _sample_fill_transform(crop_size: tuple[int, int], canvas_cfg: Mapping[str, Any], rng: np.random.Generator,
                           object_box: Roi, fill_range: tuple[float, float]) -> CanvasTransform:
    """``canvas.fill`` mode of :func:`sample_transform`."""
    size = int(canvas_cfg["size"])
    h, w = crop_size
    ox0, oy0, ox1, oy1 = object_box
    ow, oh = max(1, ox1 - ox0), max(1, oy1 - oy0)
    lo, hi = fill_range
    fill = float(rng.uniform(lo, hi)) if hi > lo else lo
    max_rot = float(canvas_cfg["rotation_deg"])
    rotation = float(rng.uniform(-max_rot, max_rot)) if max_rot > 0 else 0.0
    theta = math.radians(rotation)
    c, s = abs(math.cos(theta)), abs(math.sin(theta))
    factor = math.sqrt(fill * size * size / (ow * oh))
    margin = float(canvas_cfg["margin"]) * size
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



STYLES = ("removal", "video")
VIDEO_WHERE = ("table", "placement", "other_slot", "frame_edge")  # canvas.video_where keys


@dataclass(frozen=True)
class StyleSettings:
    """The ``canvas.*`` keys of :func:`apply_style` (defaults = datagen/defaults.yaml)."""

    video_fraction: float = 0.5
    # where the pick object lies in a video-style START (relative weights; see place_pick_object_in_start)
    video_where: Mapping[str, float] = field(default_factory=lambda: {
        "table": 0.35, "placement": 0.2, "other_slot": 0.15, "frame_edge": 0.3})
    photometric_jitter: bool = True
    jitter_exposure: float = 0.1
    jitter_white_balance: float = 0.04
    jitter_noise: float = 4.0
    jitter_jpeg: tuple[int, int] = (60, 95)
    motion_blur_prob: float = 0.2
    motion_blur_max: float = 0.02
    defocus_prob: float = 0.25
    defocus_max: float = 0.006
    light_gradient: float = 0.35
    shadow_prob: float = 0.35
    glare_prob: float = 0.25
    clutter_copies: tuple[int, int] = (0, 2)
    clutter_placements: tuple[int, int] = (0, 1)

    @classmethod
    def from_config(cls, canvas_cfg: Mapping[str, Any]) -> "StyleSettings":
        d = cls()
        get = lambda key: canvas_cfg.get(key, getattr(d, key))  # noqa: E731
        fraction = 1.0 if canvas_cfg.get("pick_object_in_start", False) else float(get("video_fraction"))
        return cls(
            video_fraction=fraction,
            video_where={name: float(weight) for name, weight in dict(get("video_where")).items()},
            photometric_jitter=bool(get("photometric_jitter")),
            jitter_exposure=float(get("jitter_exposure")),
            jitter_white_balance=float(get("jitter_white_balance")),
            jitter_noise=float(get("jitter_noise")),
            jitter_jpeg=tuple(int(v) for v in get("jitter_jpeg")),  # type: ignore[arg-type]
            motion_blur_prob=float(get("motion_blur_prob")),
            motion_blur_max=float(get("motion_blur_max")),
            defocus_prob=float(get("defocus_prob")),
            defocus_max=float(get("defocus_max")),
            light_gradient=float(get("light_gradient")),
            shadow_prob=float(get("shadow_prob")),
            glare_prob=float(get("glare_prob")),
            clutter_copies=tuple(int(v) for v in get("clutter_copies")),  # type: ignore[arg-type]
            clutter_placements=tuple(int(v) for v in get("clutter_placements")),  # type: ignore[arg-type]
        )


def _value(cfg: Mapping[str, Any], key: str) -> Any:
    node: Any = cfg
    for part in key.split("."):
        node = node[part]
    return node


def need(cfg: Mapping[str, Any], ok: bool, key: str, what: str) -> None:
    """One-line UserError naming the key, as datagen's validate_config writes it."""
    if not ok:
        raise UserError(f"config: {key} must be {what}, got {_value(cfg, key)!r}")


def _is_range(value: Any, lo: float, hi: float, integer: bool = False) -> bool:
    kinds = (int,) if integer else (int, float)
    return (isinstance(value, list) and len(value) == 2 and all(isinstance(v, kinds) and not isinstance(v, bool) for v in value)
            and lo <= value[0] <= value[1] <= hi)


def validate_config(cfg: Mapping[str, Any]) -> None:
    """Range checks of the domain-randomization keys (types are checked by load_config): the
    ``canvas.*`` style and camera keys here, and the procedural renderer's ``source.*`` and the
    procedural outpainter's ``outpaint.*`` randomization keys. One-line UserError naming the key."""
    src = cfg["source"]
    need(cfg, 0.0 <= src.perspective_deg <= 60.0, "source.perspective_deg", "in [0, 60]")
    need(cfg, _is_range(src.focal, 0.2, 20.0), "source.focal", "[lo, hi] with 0.2 <= lo <= hi <= 20")
    need(cfg, 0.0 <= src.texture_prob <= 1.0, "source.texture_prob", "in [0, 1]")
    need(cfg, 0.0 <= src.pick_texture_prob <= 1.0, "source.pick_texture_prob", "in [0, 1]")
    need(cfg, _is_range(src.specular_gain, 0.0, 10.0), "source.specular_gain", "[lo, hi] with 0 <= lo <= hi <= 10")
    out = cfg["outpaint"]
    need(cfg, out.work_side >= 64, "outpaint.work_side", ">= 64")
    need(cfg, 0.0 <= out.texture_prob <= 1.0, "outpaint.texture_prob", "in [0, 1]")
    need(cfg, _is_range(out.distractors, 0, 32, integer=True), "outpaint.distractors", "[lo, hi] integers with 0 <= lo <= hi <= 32")
    need(cfg, 0.0 <= out.clutter_near <= 1.0, "outpaint.clutter_near", "in [0, 1]")
    c = cfg["canvas"]
    where = c.video_where
    need(cfg, isinstance(where, Mapping) and set(where) <= set(VIDEO_WHERE), "canvas.video_where",
         f"a mapping with keys among {', '.join(VIDEO_WHERE)}")
    for name in where:
        weight = where[name]
        need(cfg, isinstance(weight, (int, float)) and not isinstance(weight, bool) and 0.0 <= weight <= 1.0,
             f"canvas.video_where.{name}", "a weight in [0, 1]")
    need(cfg, sum(float(w) for w in where.values()) > 0 or c.video_fraction == 0, "canvas.video_where",
         "a mapping with at least one weight > 0 (or canvas.video_fraction 0)")
    for key in ("video_fraction", "motion_blur_prob", "defocus_prob", "shadow_prob", "glare_prob"):
        need(cfg, 0.0 <= c[key] <= 1.0, f"canvas.{key}", "in [0, 1]")
    need(cfg, 0.0 <= c.jitter_exposure < 1.0, "canvas.jitter_exposure", "in [0, 1)")
    need(cfg, 0.0 <= c.jitter_white_balance < 1.0, "canvas.jitter_white_balance", "in [0, 1)")
    need(cfg, 0.0 <= c.jitter_noise <= 64.0, "canvas.jitter_noise", "in [0, 64] (grey levels)")
    need(cfg, _is_range(c.jitter_jpeg, 1, 100, integer=True), "canvas.jitter_jpeg", "[lo, hi] integers with 1 <= lo <= hi <= 100")
    need(cfg, 0.0 <= c.motion_blur_max <= 0.2, "canvas.motion_blur_max", "in [0, 0.2] (fraction of the side)")
    need(cfg, 0.0 <= c.defocus_max <= 0.05, "canvas.defocus_max", "in [0, 0.05] (fraction of the side)")
    need(cfg, 0.0 <= c.light_gradient < 1.0, "canvas.light_gradient", "in [0, 1)")
    need(cfg, _is_range(c.clutter_copies, 0, 16, integer=True), "canvas.clutter_copies", "[lo, hi] integers with 0 <= lo <= hi <= 16")
    need(cfg, _is_range(c.clutter_placements, 0, 4, integer=True), "canvas.clutter_placements", "[lo, hi] integers with 0 <= lo <= hi <= 4")


def sample_style(seed: int, video_fraction: float) -> str:
    """``"video"`` for a ``video_fraction`` share of unit seeds, else ``"removal"`` (deterministic)."""
    return "video" if video_fraction > 0 and derive_fraction(seed, "style") < video_fraction else "removal"


def free_table(transform: CanvasTransform, alpha_roi: np.ndarray, pad: int = 2) -> np.ndarray:
    """bool (S, S): True where the table is free, i.e. outside the placed foreground (alpha > 0),
    grown by ``pad`` px (so a pasted object never touches a slot or the pick object)."""
    size = transform.canvas_size
    occupied = full_mask(alpha_roi > 0, transform.roi, size)
    if pad > 0:
        occupied = cv2.dilate(occupied.view(np.uint8), np.ones((2 * pad + 1, 2 * pad + 1), np.uint8)).view(bool)
    return ~occupied


def _cutout(crop: np.ndarray, mask: np.ndarray, alpha: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """The bounding-box patch of ``mask`` in ``crop`` and its soft alpha, or None when empty."""
    bx, by, bw, bh = cv2.boundingRect(np.ascontiguousarray(mask).view(np.uint8))
    if bw == 0 or bh == 0:
        return None
    patch = np.ascontiguousarray(crop[by:by + bh, bx:bx + bw])
    if alpha is None:
        patch_alpha = cv2.GaussianBlur(mask[by:by + bh, bx:bx + bw].astype(np.float32), (3, 3), 0)
    else:
        patch_alpha = np.ascontiguousarray(alpha[by:by + bh, bx:bx + bw], dtype=np.float32)
    return patch, patch_alpha


def _paste_free(
    frames: Sequence[np.ndarray],
    patch: np.ndarray,
    patch_alpha: np.ndarray,
    factor: float,
    free: np.ndarray,
    rng: np.random.Generator,
    attempts: int = 24,
    shadow: bool = True,
    centers: np.ndarray | None = None,
    visible: tuple[float, float] | None = None,
    update_free: bool = True,
) -> dict[str, Any]:
    """Paste ``patch`` (rotated at random, scaled by ``factor``) on every frame of ``frames`` (in
    place, identically) where its alpha lies wholly on ``free`` (S, S) bool; a soft contact shadow
    goes under it. ``centers`` (N, 2) float (x, y): candidate centres (default: anywhere on the
    canvas). ``visible`` (lo, hi): the patch may stick out of the frame, keeping this share of its
    alpha in view (default: wholly inside). With ``update_free`` the pasted object is marked occupied
    in ``free``. Returns what was done."""
    size = free.shape[0]
    rotation = float(rng.uniform(-180.0, 180.0))
    ph, pw = patch.shape[:2]
    full_area = float(patch_alpha.sum()) * factor * factor
    for attempt in range(attempts):
        if centers is None:
            center = (float(rng.uniform(0, size - 1)), float(rng.uniform(0, size - 1)))
        else:
            pick = centers[int(rng.integers(0, len(centers)))]
            center = (float(pick[0]), float(pick[1]))
        matrix = affine_matrix((ph, pw), factor, rotation, center)
        corners = np.array([[-0.5, -0.5], [pw - 0.5, -0.5], [-0.5, ph - 0.5], [pw - 0.5, ph - 0.5]])
        pts = transform_points(matrix, corners)
        inside = not (pts[:, 0].min() < 0 or pts[:, 1].min() < 0 or pts[:, 0].max() >= size or pts[:, 1].max() >= size)
        if visible is None and not inside:
            continue
        roi = bbox_roi(pts, size, pad=1)
        if roi[2] <= roi[0] or roi[3] <= roi[1]:
            continue
        warped_alpha = warp_alpha(patch_alpha, matrix, roi)
        body = warped_alpha > 0
        if not body.any() or not free[roi[1]:roi[3], roi[0]:roi[2]][body].all():
            continue
        if visible is not None and not visible[0] <= float(warped_alpha.sum()) / max(full_area, 1e-6) <= visible[1]:
            continue
        warped = warp_image(patch, matrix, roi)
        shadow_info: dict[str, Any] | None = None
        if shadow:
            # a soft contact shadow, offset a little, under the object (clipped to the ROI)
            dx, dy = rng.uniform(-0.08, 0.08, 2) * max(roi[2] - roi[0], roi[3] - roi[1])
            strength = float(rng.uniform(0.2, 0.5))
            shifted = cv2.warpAffine(warped_alpha, np.float32([[1, 0, dx], [0, 1, dy]]), warped_alpha.shape[::-1])
            soft = cv2.GaussianBlur(shifted, (0, 0), max(1.0, 0.04 * max(roi[2] - roi[0], roi[3] - roi[1])))
            shade = 1.0 - strength * soft * free[roi[1]:roi[3], roi[0]:roi[2]]
            shadow_info = {"dx": round(float(dx), 3), "dy": round(float(dy), 3), "strength": round(strength, 4)}
        for frame in frames:
            region = frame[roi[1]:roi[3], roi[0]:roi[2]]
            if shadow:
                region[...] = cv2.convertScaleAbs(region.astype(np.float32) * shade[..., None])
            region[...] = blend(warped, region, warped_alpha)
        if update_free:
            free[roi[1]:roi[3], roi[0]:roi[2]] &= ~body
        info = {"placed": True, "center_x": round(center[0], 4), "center_y": round(center[1], 4), "factor": round(factor, 6),
                "rotation_deg": round(rotation, 6), "roi": list(roi), "attempts": attempt + 1, "shadow": shadow_info}
        if visible is not None:
            info["visible"] = round(float(warped_alpha.sum()) / max(full_area, 1e-6), 4)
        return info
    return {"placed": False, "why": "no free table area outside the placed crop"}



def video_where_order(seed: int, weights: Mapping[str, float]) -> list[str]:
    """Where the pick object lies in a video-style START: the location drawn by ``weights`` from the
    unit seed first, then the other locations of non-zero weight (heaviest first) as fallbacks."""
    names = [name for name in VIDEO_WHERE if float(weights.get(name, 0.0)) > 0]
    if not names:
        return []
    total = sum(float(weights[name]) for name in names)
    u, acc, first = derive_fraction(seed, "video_where") * total, 0.0, names[-1]
    for name in names:
        acc += float(weights[name])
        if u < acc:
            first = name
            break
    rest = sorted((n for n in names if n != first), key=lambda n: (-float(weights[n]), VIDEO_WHERE.index(n)))
    return [first, *rest]


def _keepout(slot: SlotAnnotation, transform: CanvasTransform) -> np.ndarray:
    """bool (S, S): the target slot and the pick object in it, grown by a quarter of the object's
    size: what a START object must not cover (the slot has to stay visible and empty)."""
    size = transform.canvas_size
    slot_patch, object_patch = warp_masks([slot.slot_mask, slot.object_mask], transform.matrix, transform.roi)
    both = full_mask(slot_patch | object_patch, transform.roi, size)
    grow = max(2, int(round(0.25 * math.sqrt(max(1, int(object_patch.sum()))))))
    return cv2.dilate(both.view(np.uint8), np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)).view(bool)


def _edge_centres(size: int, reach: float, rng: np.random.Generator, count: int = 64) -> np.ndarray:
    """(count, 2) candidate centres within ``reach`` px of a frame edge (either side of it)."""
    side = rng.integers(0, 4, count)
    along = rng.uniform(0, size - 1, count)
    across = rng.uniform(-0.5 * reach, reach, count)
    x = np.where(side == 0, across, np.where(side == 1, size - 1 - across, along))
    y = np.where(side == 2, across, np.where(side == 3, size - 1 - across, along))
    return np.stack([x, y], axis=1)


def move_from_other_slot(
    end: np.ndarray, image: ObjectCentricImage, slot: SlotAnnotation, transform: CanvasTransform, keepout: np.ndarray,
    rng: np.random.Generator,
) -> dict[str, Any]:
    """The video style's "other slot": the pick object came from another filled slot of the same
    placement object. START already shows that slot filled; END gets it empty, from the source's
    true start image of that slot (oracle sources only), in place on ``end`` (S, S, 3)."""
    size = transform.canvas_size
    # an object that stuck out past the placement object would need the background under it: skipped
    partners = [other for other in image.slots
                if other.slot_id != slot.slot_id and other.start_image is not None
                and (other.start_alpha is None or np.array_equal(other.start_alpha, image.foreground_alpha))]
    for index in rng.permutation(len(partners)):
        other = partners[int(index)]
        changed = np.any(other.start_image != image.end_image, axis=2)
        if not changed.any():
            continue
        soft = cv2.GaussianBlur(cv2.dilate(changed.view(np.uint8), np.ones((5, 5), np.uint8)).astype(np.float32), (3, 3), 0)
        soft *= image.foreground_alpha.astype(np.float32, copy=False)
        alpha_patch = warp_alpha(soft, transform.matrix, transform.roi)
        area = full_mask(alpha_patch > 0, transform.roi, size)
        if not area.any() or (area & keepout).any():
            continue
        roi = sub_roi(transform.roi, alpha_patch > 0)
        if roi is None:
            continue
        pixels = warp_image(other.start_image, transform.matrix, roi)
        alpha = warp_alpha(soft, transform.matrix, roi)
        region = end[roi[1]:roi[3], roi[0]:roi[2]]
        region[...] = blend(pixels, region, alpha)
        return {"placed": True, "where": "other_slot", "from_slot_id": int(other.slot_id), "roi": list(roi)}
    return {"placed": False, "why": "no other filled slot with a true start image away from the target slot"}


def place_object_elsewhere(
    start: np.ndarray,
    end_crop: np.ndarray,
    object_mask: np.ndarray,
    transform: CanvasTransform,
    seed: int,
    free: np.ndarray | None = None,
) -> dict[str, Any]:
    """The video style on the free table: paste the pick object (cut from the END crop with its mask)
    away from the placed object, in place on ``start`` (S, S, 3) only. ``free`` (S, S) bool: where it
    may go (default: outside the placed crop's bounding box). Tries the placed scale (x 0.85-1.15),
    then smaller (a farther object). Returns what was done."""
    rng = np.random.default_rng(derive_seed(seed, "pick_object_in_start"))
    cut = _cutout(end_crop, object_mask)
    if cut is None:
        return {"placed": False, "why": "empty object mask"}
    if free is None:
        free = np.ones((transform.canvas_size,) * 2, bool)
        x0, y0, x1, y1 = transform.roi
        free[y0:y1, x0:x1] = False
    jitter = float(rng.uniform(0.85, 1.15))
    info: dict[str, Any] = {"placed": False, "why": "no free table area outside the placed crop"}
    for shrink in (1.0, 0.75, 0.5):
        info = _paste_free([start], cut[0], cut[1], transform.factor * jitter * shrink, free, rng, attempts=24)
        if info["placed"]:
            return dict(info, where="table")
    return info


def place_pick_object_in_start(
    start: np.ndarray,
    end: np.ndarray,
    image: ObjectCentricImage,
    slot: SlotAnnotation,
    transform: CanvasTransform,
    alpha_roi: np.ndarray,
    seed: int,
    free: np.ndarray,
    settings: "StyleSettings",
) -> dict[str, Any]:
    """The video style: the pick object is somewhere else in START (``canvas.video_where``): on the
    free table, lying on the placement object away from the target slot, in another slot of it
    (END shows that slot emptied), or half out of view at the frame edge. The first location that
    fits wins (the drawn one, then the fallbacks); ``start`` / ``end`` change in place."""
    tried: list[dict[str, Any]] = []
    order = video_where_order(seed, settings.video_where)
    if not order:
        return {"placed": False, "why": "canvas.video_where gives no location a weight"}
    keepout = _keepout(slot, transform)
    cut = _cutout(image.end_image, slot.object_mask)
    for where in order:
        rng = np.random.default_rng(derive_seed(seed, "pick_object_in_start", where))
        if where == "table":
            info = place_object_elsewhere(start, image.end_image, slot.object_mask, transform, seed, free)
        elif where == "other_slot":
            info = move_from_other_slot(end, image, slot, transform, keepout, rng)
        elif cut is None:
            info = {"placed": False, "why": "empty object mask"}
        else:
            factor = transform.factor * float(rng.uniform(0.85, 1.15))
            allowed = ~keepout
            if where == "placement":
                # centres on the placed object (its alpha), away from the target slot
                on_object = full_mask(alpha_roi > 0.5, transform.roi, transform.canvas_size) & allowed
                ys, xs = np.nonzero(on_object)
                if len(xs) == 0:
                    info = {"placed": False, "why": "the placed object is all target slot"}
                else:
                    pick = rng.integers(0, len(xs), 64)
                    centres = np.stack([xs[pick], ys[pick]], axis=1).astype(np.float64)
                    info = _paste_free([start], cut[0], cut[1], factor, allowed, rng, attempts=24, centers=centres,
                                       update_free=False)
            else:  # frame_edge: a hand bringing it in, or the object at the border of the view
                reach = 0.5 * factor * max(cut[0].shape[:2])
                info = _paste_free([start], cut[0], cut[1], factor, allowed, rng, attempts=24,
                                   centers=_edge_centres(transform.canvas_size, reach, rng), visible=(0.25, 0.85),
                                   update_free=False)
            if info["placed"]:
                info["where"] = where
        if info["placed"]:
            if tried:
                info["fallback_from"] = [t["where"] for t in tried]
            return info
        tried.append({"where": where, "why": info.get("why", "")})
    return {"placed": False, "why": "; ".join(f"{t['where']}: {t['why']}" for t in tried)}


def paste_clutter(
    frames: Sequence[np.ndarray],
    image: ObjectCentricImage,
    slot: SlotAnnotation,
    transform: CanvasTransform,
    free: np.ndarray,
    seed: int,
    settings: StyleSettings,
) -> list[dict[str, Any]]:
    """Copies of the pick object and smaller copies of the placement object on the free table of
    every frame alike (in place). Returns one record per attempted copy."""
    rng = np.random.default_rng(derive_seed(seed, "clutter"))
    lo, hi = settings.clutter_copies
    copies = int(rng.integers(lo, hi + 1)) if hi > lo else lo
    lo, hi = settings.clutter_placements
    placements = int(rng.integers(lo, hi + 1)) if hi > lo else lo
    out: list[dict[str, Any]] = []
    if placements:
        whole = _cutout(image.end_image, image.foreground_alpha > 0, image.foreground_alpha)
        for _ in range(placements if whole is not None else 0):
            factor = transform.factor * float(rng.uniform(0.3, 0.7))
            info = _paste_free(frames, whole[0], whole[1], factor, free, rng, attempts=12, shadow=False)
            out.append({"kind": "placement_object", **info})
    if copies:
        pick = _cutout(image.end_image, slot.object_mask)
        for _ in range(copies if pick is not None else 0):
            info = _paste_free(frames, pick[0], pick[1], transform.factor * float(rng.uniform(0.75, 1.2)), free, rng, attempts=12)
            out.append({"kind": "pick_object", **info})
    return out


def _smooth_field(rng: np.random.Generator, size: int, cells: int = 4) -> np.ndarray:
    """A smooth (size, size) float32 field in about [-1, 1]: a random linear ramp + low-frequency noise."""
    coarse = 32
    yy, xx = np.mgrid[0:coarse, 0:coarse].astype(np.float32) / (coarse - 1) - 0.5
    a = float(rng.uniform(0, 2 * np.pi))
    field = 2.0 * (np.cos(a) * xx + np.sin(a) * yy)
    noise = cv2.resize(rng.standard_normal((cells, cells)).astype(np.float32), (coarse, coarse), interpolation=cv2.INTER_CUBIC)
    field = 0.6 * field + 0.4 * np.clip(noise, -2, 2) / 2
    return cv2.resize(field.astype(np.float32), (size, size), interpolation=cv2.INTER_LINEAR)


def scene_light(size: int, seed: int, settings: StyleSettings) -> tuple[np.ndarray | None, np.ndarray | None, float, dict[str, Any]]:
    """The scene's light, the same on both frames: gain (S, S, 3) float32 (gradient x cast shadow),
    additive glare (S, S, 3) float32 in grey levels, and a defocus sigma (px; 0: sharp). None where
    there is nothing."""
    rng = np.random.default_rng(derive_seed(seed, "scene_light"))
    info: dict[str, Any] = {}
    gain: np.ndarray | None = None
    if settings.light_gradient > 0:
        amount = float(rng.uniform(0.0, settings.light_gradient))
        gain = 1.0 + amount * _smooth_field(rng, size)
        info["gradient"] = round(amount, 4)
    if settings.shadow_prob > 0 and rng.random() < settings.shadow_prob:
        # a shadow from something out of view: a big blurred polygon (or bars, as of a window frame)
        work = min(size, 256)
        mask = np.zeros((work, work), np.uint8)
        bars = bool(rng.random() < 0.3)
        if bars:
            angle = float(rng.uniform(0, np.pi))
            for _ in range(int(rng.integers(1, 4))):
                offset = float(rng.uniform(-0.5, 0.5)) * work
                width = float(rng.uniform(0.03, 0.12)) * work
                c, s_ = np.cos(angle), np.sin(angle)
                mid = np.array([work / 2 + offset * -s_, work / 2 + offset * c])
                d = np.array([c, s_]) * work * 1.5
                n = np.array([-s_, c]) * width / 2
                pts = np.array([mid - d - n, mid + d - n, mid + d + n, mid - d + n], np.int32)
                cv2.fillPoly(mask, [pts], 255)
        else:
            cx, cy = rng.uniform(-0.2, 1.2, 2) * work
            angles = np.sort(rng.uniform(0, 2 * np.pi, 6))
            radii = rng.uniform(0.3, 0.9, 6) * work
            pts = np.stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)], 1)
            cv2.fillPoly(mask, [pts.astype(np.int32)], 255)
        blur = float(rng.uniform(0.003, 0.05)) * work
        soft = cv2.GaussianBlur(mask.astype(np.float32) / 255.0, (0, 0), max(0.5, blur))
        strength = float(rng.uniform(0.2, 0.55))
        shade = 1.0 - strength * cv2.resize(soft, (size, size), interpolation=cv2.INTER_LINEAR)
        gain = shade if gain is None else gain * shade
        info["cast_shadow"] = {"bars": bars, "blur_px": round(blur * size / work, 3), "strength": round(strength, 4)}
    glare: np.ndarray | None = None
    if settings.glare_prob > 0 and rng.random() < settings.glare_prob:
        work = 64
        spots = np.zeros((work, work), np.float32)
        count = int(rng.integers(1, 4))
        for _ in range(count):
            cx, cy = rng.uniform(0, work, 2)
            rx, ry = rng.uniform(0.02, 0.15, 2) * work
            yy, xx = np.mgrid[0:work, 0:work].astype(np.float32)
            spots += np.exp(-(((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2)).astype(np.float32) * float(rng.uniform(0.3, 1.0))
        amplitude = float(rng.uniform(40.0, 140.0))
        glare = cv2.resize(np.clip(spots, 0, 1.5), (size, size), interpolation=cv2.INTER_CUBIC) * amplitude
        info["glare"] = {"spots": count, "amplitude": round(amplitude, 3)}
    sigma = 0.0
    if settings.defocus_prob > 0 and settings.defocus_max > 0 and rng.random() < settings.defocus_prob:
        sigma = float(rng.uniform(0.25, 1.0)) * settings.defocus_max * size
        info["defocus_sigma_px"] = round(sigma, 4)
    gain3 = None if gain is None else cv2.merge([gain, gain, gain])
    glare3 = None if glare is None else cv2.merge([glare, glare, glare])
    return gain3, glare3, sigma, info


def light_frame(image: np.ndarray, gain: np.ndarray | None, glare: np.ndarray | None, sigma: float) -> np.ndarray:
    """``image * gain + glare`` (rounded), then the defocus blur (RGB uint8 (S, S, 3) -> new array)."""
    out = image
    if gain is not None:
        out = cv2.multiply(out, gain, dtype=cv2.CV_8U)  # uint8 x float32 -> rounded, saturated uint8
    if glare is not None:
        out = cv2.add(out, glare, dtype=cv2.CV_8U)
    if sigma > 0.3:
        out = cv2.GaussianBlur(out, (0, 0), sigma)
    return out if out is not image else image.copy()


def motion_blur(image: np.ndarray, seed: int, settings: StyleSettings) -> tuple[np.ndarray, dict[str, Any] | None]:
    """Camera motion blur of one frame (a line kernel) with probability ``motion_blur_prob``."""
    rng = np.random.default_rng(derive_seed(seed, "motion_blur"))
    if settings.motion_blur_prob <= 0 or settings.motion_blur_max <= 0 or rng.random() >= settings.motion_blur_prob:
        return image, None
    length = float(rng.uniform(0.2, 1.0)) * settings.motion_blur_max * image.shape[0]
    if length < 1.5:
        return image, None
    angle = float(rng.uniform(0, 180))
    k = int(np.ceil(length)) | 1
    kernel = np.zeros((k, k), np.float32)
    c = (k - 1) / 2.0
    dx, dy = np.cos(np.deg2rad(angle)) * length / 2, np.sin(np.deg2rad(angle)) * length / 2
    p0 = (int(round((c - dx) * 16)), int(round((c - dy) * 16)))
    p1 = (int(round((c + dx) * 16)), int(round((c + dy) * 16)))
    cv2.line(kernel, p0, p1, 1.0, 1, cv2.LINE_AA, 4)
    kernel /= max(float(kernel.sum()), 1e-6)
    return cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT), {"length_px": round(length, 3), "angle_deg": round(angle, 3)}


def photometric_jitter(image: np.ndarray, seed: int, settings: StyleSettings | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """``canvas.photometric_jitter``, one frame: exposure gain, white balance (per-channel gains), an
    offset, Gaussian sensor noise and a JPEG round trip (RGB uint8 (S, S, 3) -> same)."""
    settings = settings or StyleSettings()
    rng = np.random.default_rng(derive_seed(seed, "photometric_jitter"))
    e, w = settings.jitter_exposure, settings.jitter_white_balance
    gain = float(rng.uniform(1.0 - e, 1.0 + e))
    balance = rng.uniform(1.0 - w, 1.0 + w, 3)
    offset = float(rng.uniform(-6.0, 6.0))
    noise_sigma = float(rng.uniform(0.0, settings.jitter_noise))
    q_lo, q_hi = settings.jitter_jpeg
    quality = int(rng.integers(q_lo, q_hi + 1))
    scale = tuple(float(v) for v in gain * balance) + (0.0,)
    out = cv2.multiply(image, scale, dtype=cv2.CV_8U)  # per-channel gain, rounded and saturated
    if noise_sigma > 0 or offset:
        # integer sensor noise (+ the offset) from cv2's generator, seeded from this frame's stream:
        # several times faster than numpy's normal at 1024² x 3
        noise = np.empty(image.shape, np.int16)
        cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
        cv2.randn(noise, (offset,) * 3, (noise_sigma,) * 3)
        out = cv2.add(out, noise, dtype=cv2.CV_8U)
    if quality < 100:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if ok:
            out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    return out, {"gain": round(gain, 6), "white_balance": [round(float(b), 6) for b in balance], "offset": round(offset, 6),
                 "noise_sigma": round(noise_sigma, 6), "jpeg_quality": quality}


def apply_style(
    start: np.ndarray,
    end: np.ndarray,
    image: ObjectCentricImage,
    slot: SlotAnnotation,
    transform: CanvasTransform,
    alpha_roi: np.ndarray,
    seed: int,
    canvas_cfg: Mapping[str, Any],
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """The composited START / END (S, S, 3) uint8 -> the styled pair and the sample-json extras.

    ``image`` / ``slot``: the object-centric source and the slot of this triplet (the pick object is
    cut from ``image.end_image`` with ``slot.object_mask``); ``transform`` / ``alpha_roi``: the
    placement and the placed END alpha in its ROI; ``seed``: the unit seed. ``start`` and ``end``
    may be modified in place. The masks of the triplet are not affected by anything done here.
    """
    settings = StyleSettings.from_config(canvas_cfg)
    extras: dict[str, Any] = {}
    needs_table = settings.video_fraction > 0 or settings.clutter_copies[1] > 0 or settings.clutter_placements[1] > 0
    free = free_table(transform, alpha_roi) if needs_table else None
    if free is not None and (settings.clutter_copies[1] > 0 or settings.clutter_placements[1] > 0):
        extras["clutter"] = paste_clutter([start, end], image, slot, transform, free, seed, settings)
    style = sample_style(seed, settings.video_fraction)
    if style == "video":
        assert free is not None
        info = place_pick_object_in_start(start, end, image, slot, transform, alpha_roi, seed, free, settings)
        extras["pick_object_in_start"] = info
        if not info["placed"]:
            style = "removal"  # nowhere to put it: honestly a removal-style triplet
    extras["style"] = style
    gain, glare, sigma, light_info = scene_light(transform.canvas_size, seed, settings)
    if light_info:
        start, end = light_frame(start, gain, glare, sigma), light_frame(end, gain, glare, sigma)
        extras["scene_light"] = light_info
    camera: dict[str, Any] = {}
    for name in ("start", "end"):
        frame = start if name == "start" else end
        frame_seed = derive_seed(seed, "camera", name)
        frame, blur = motion_blur(frame, frame_seed, settings)
        record: dict[str, Any] = {"motion_blur": blur}
        if settings.photometric_jitter:
            frame, record["photometric_jitter"] = photometric_jitter(frame, frame_seed, settings)
        camera[name] = record
        if name == "start":
            start = frame
        else:
            end = frame
    extras["camera"] = camera
    return start, end, extras
