"""The video style: the pick object also lies elsewhere in START (``canvas.video_where``)."""
from __future__ import annotations

import math
from typing import Any, Mapping

import cv2
import numpy as np

from datagen.canvas.composite import PlacedCrop, PlacedPair
from datagen.canvas.geometry import CanvasTransform, blend, dilated_full_mask, full_mask, sub_roi, warp_alpha, warp_image
from datagen.canvas.paste import cutout, paste_free
from datagen.canvas.settings import VIDEO_WHERE, StyleSettings
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.imageio import differing_pixels
from slotnet.seeding import derive_fraction, derive_seed


def sample_style(seed: int, video_fraction: float) -> str:
    """``"video"`` for a ``video_fraction`` share of unit seeds, else ``"removal"`` (deterministic)."""
    return "video" if video_fraction > 0 and derive_fraction(seed, "style") < video_fraction else "removal"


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


def keepout_mask(crop: PlacedCrop) -> np.ndarray:
    """bool (S, S): the target slot and the pick object in it (as the crop placed them), grown by a
    quarter of the object's size: what a START object must not cover (the slot has to stay visible
    and empty)."""
    transform = crop.transform
    area = cv2.countNonZero(np.ascontiguousarray(crop.object_roi).view(np.uint8))  # = object_roi.sum(), 20x faster
    grow = max(2, int(round(0.25 * math.sqrt(max(1, area)))))
    return dilated_full_mask(crop.slot_roi | crop.object_roi, transform.roi, transform.canvas_size, grow)


def edge_centres(size: int, reach: float, rng: np.random.Generator, count: int = 64) -> np.ndarray:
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
        changed = differing_pixels(other.start_image, image.end_image)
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
    cut: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Any]:
    """The video style on the free table: paste the pick object (cut from the END crop with its mask)
    away from the placed object, in place on ``start`` (S, S, 3) only. ``free`` (S, S) bool: where it
    may go (default: outside the placed crop's bounding box). Tries the placed scale (x 0.85-1.15),
    then smaller (a farther object). ``cut``: the cut-out, when the caller has it already. Returns what was done."""
    rng = np.random.default_rng(derive_seed(seed, "pick_object_in_start"))
    cut = cutout(end_crop, object_mask) if cut is None else cut
    if cut is None:
        return {"placed": False, "why": "empty object mask"}
    if free is None:
        free = np.ones((transform.canvas_size,) * 2, bool)
        x0, y0, x1, y1 = transform.roi
        free[y0:y1, x0:x1] = False
    jitter = float(rng.uniform(0.85, 1.15))
    info: dict[str, Any] = {"placed": False, "why": "no free table area outside the placed crop"}
    for shrink in (1.0, 0.75, 0.5):
        info = paste_free([start], cut[0], cut[1], transform.factor * jitter * shrink, free, rng, attempts=24)
        if info["placed"]:
            return dict(info, where="table")
    return info


def _lay_near(pair: PlacedPair, where: str, cut: tuple[np.ndarray, np.ndarray], keepout: np.ndarray,
              rng: np.random.Generator) -> dict[str, Any]:
    """``placement`` (lying on the placed object, away from the target slot) or ``frame_edge`` (half
    out of view, as held by a hand coming in), in place on START."""
    transform = pair.transform
    factor = transform.factor * float(rng.uniform(0.85, 1.15))
    allowed = ~keepout
    if where == "placement":
        # centres on the placed object (its alpha), away from the target slot
        on_object = full_mask(pair.alpha_roi > 0.5, transform.roi, transform.canvas_size) & allowed
        ys, xs = np.nonzero(on_object)
        if len(xs) == 0:
            return {"placed": False, "why": "the placed object is all target slot"}
        pick = rng.integers(0, len(xs), 64)
        centres = np.stack([xs[pick], ys[pick]], axis=1).astype(np.float64)
        return paste_free([pair.start], cut[0], cut[1], factor, allowed, rng, attempts=24, centers=centres,
                          update_free=False)
    reach = 0.5 * factor * max(cut[0].shape[:2])
    return paste_free([pair.start], cut[0], cut[1], factor, allowed, rng, attempts=24,
                      centers=edge_centres(transform.canvas_size, reach, rng), visible=(0.25, 0.85), update_free=False)


def place_pick_object_in_start(pair: PlacedPair, free: np.ndarray, settings: StyleSettings) -> dict[str, Any]:
    """The video style: the pick object is somewhere else in START (``canvas.video_where``): on the
    free table, lying on the placement object away from the target slot, in another slot of it
    (END shows that slot emptied), or half out of view at the frame edge. The first location that
    fits wins (the drawn one, then the fallbacks); ``pair.start`` / ``pair.end`` change in place."""
    tried: list[dict[str, Any]] = []
    order = video_where_order(pair.seed, settings.video_where)
    if not order:
        return {"placed": False, "why": "canvas.video_where gives no location a weight"}
    image, slot, transform = pair.image, pair.slot, pair.transform
    keepout = keepout_mask(pair.crop)
    cut = cutout(image.end_image, slot.object_mask)
    for where in order:
        rng = np.random.default_rng(derive_seed(pair.seed, "pick_object_in_start", where))
        if where == "table":
            info = place_object_elsewhere(pair.start, image.end_image, slot.object_mask, transform, pair.seed, free, cut)
        elif where == "other_slot":
            info = move_from_other_slot(pair.end, image, slot, transform, keepout, rng)
        elif cut is None:
            info = {"placed": False, "why": "empty object mask"}
        else:
            info = _lay_near(pair, where, cut, keepout, rng)
            if info["placed"]:
                info["where"] = where
        if info["placed"]:
            pair.mark_changed((info["roi"][0], info["roi"][1], info["roi"][2], info["roi"][3]))  # START or END alone
            if tried:
                info["fallback_from"] = [t["where"] for t in tried]
            return info
        tried.append({"where": where, "why": info.get("why", "")})
    return {"placed": False, "why": "; ".join(f"{t['where']}: {t['why']}" for t in tried)}
