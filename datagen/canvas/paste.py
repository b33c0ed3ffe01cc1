"""Pasting cut-out objects on the free table of the canvas, and the clutter made that way."""
from __future__ import annotations

from typing import Any, Sequence

import cv2
import numpy as np

from datagen.canvas.composite import PlacedPair
from datagen.canvas.geometry import (
    CanvasTransform,
    affine_matrix,
    bbox_roi,
    blend,
    dilated_full_mask,
    full_mask,
    transform_points,
    warp_alpha,
    warp_image,
)
from datagen.canvas.settings import StyleSettings
from slotnet.seeding import derive_seed


def free_table(transform: CanvasTransform, alpha_roi: np.ndarray, pad: int = 2) -> np.ndarray:
    """bool (S, S): True where the table is free, i.e. outside the placed foreground (alpha > 0),
    grown by ``pad`` px (so a pasted object never touches a slot or the pick object)."""
    size = transform.canvas_size
    if pad > 0:
        return ~dilated_full_mask(alpha_roi > 0, transform.roi, size, pad)
    return ~full_mask(alpha_roi > 0, transform.roi, size)


def cutout(crop: np.ndarray, mask: np.ndarray, alpha: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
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


def _contact_shadow(warped_alpha: np.ndarray, roi: tuple[int, int, int, int], free: np.ndarray,
                    rng: np.random.Generator) -> tuple[np.ndarray, dict[str, Any]]:
    """A soft contact shadow, offset a little, under the pasted object (clipped to the ROI): the
    shade (roi_h, roi_w) float32 to multiply the frame by, and its record."""
    side = max(roi[2] - roi[0], roi[3] - roi[1])
    dx, dy = rng.uniform(-0.08, 0.08, 2) * side
    strength = float(rng.uniform(0.2, 0.5))
    shifted = cv2.warpAffine(warped_alpha, np.float32([[1, 0, dx], [0, 1, dy]]), warped_alpha.shape[::-1])
    soft = cv2.GaussianBlur(shifted, (0, 0), max(1.0, 0.04 * side))
    shade = 1.0 - strength * soft * free[roi[1]:roi[3], roi[0]:roi[2]]
    return shade, {"dx": round(float(dx), 3), "dy": round(float(dy), 3), "strength": round(strength, 4)}


def paste_free(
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
        # body wholly on the free table: no body pixel off it (a comparison, not a boolean gather)
        if not body.any() or np.any(body > free[roi[1]:roi[3], roi[0]:roi[2]]):
            continue
        if visible is not None and not visible[0] <= float(warped_alpha.sum()) / max(full_area, 1e-6) <= visible[1]:
            continue
        warped = warp_image(patch, matrix, roi)
        shade, shadow_info = _contact_shadow(warped_alpha, roi, free, rng) if shadow else (None, None)
        shade3 = None if shade is None else cv2.merge([shade, shade, shade])
        for frame in frames:
            region = frame[roi[1]:roi[3], roi[0]:roi[2]]
            if shade3 is not None:
                # the float products of ``region * shade[..., None]``; cv2's multiply has a fast path, numpy's broadcast none
                region[...] = cv2.convertScaleAbs(cv2.multiply(region.astype(np.float32), shade3))
            region[...] = blend(warped, region, warped_alpha)
        if update_free:
            free[roi[1]:roi[3], roi[0]:roi[2]] &= ~body
        info = {"placed": True, "center_x": round(center[0], 4), "center_y": round(center[1], 4), "factor": round(factor, 6),
                "rotation_deg": round(rotation, 6), "roi": list(roi), "attempts": attempt + 1, "shadow": shadow_info}
        if visible is not None:
            info["visible"] = round(float(warped_alpha.sum()) / max(full_area, 1e-6), 4)
        return info
    return {"placed": False, "why": "no free table area outside the placed crop"}


def paste_clutter(pair: PlacedPair, free: np.ndarray, settings: StyleSettings) -> list[dict[str, Any]]:
    """Copies of the pick object and smaller copies of the placement object on the free table of
    START and END alike (in place). Returns one record per attempted copy."""
    frames, image, factor = [pair.start, pair.end], pair.image, pair.transform.factor
    rng = np.random.default_rng(derive_seed(pair.seed, "clutter"))
    lo, hi = settings.clutter_copies
    copies = int(rng.integers(lo, hi + 1)) if hi > lo else lo
    lo, hi = settings.clutter_placements
    placements = int(rng.integers(lo, hi + 1)) if hi > lo else lo
    out: list[dict[str, Any]] = []
    if placements:
        whole = cutout(image.end_image, image.foreground_alpha > 0, image.foreground_alpha)
        for _ in range(placements if whole is not None else 0):
            scaled = factor * float(rng.uniform(0.3, 0.7))
            info = paste_free(frames, whole[0], whole[1], scaled, free, rng, attempts=12, shadow=False)
            out.append({"kind": "placement_object", **info})
    if copies:
        pick = cutout(image.end_image, pair.slot.object_mask)
        for _ in range(copies if pick is not None else 0):
            info = paste_free(frames, pick[0], pick[1], factor * float(rng.uniform(0.75, 1.2)), free, rng, attempts=12)
            out.append({"kind": "pick_object", **info})
    return out
