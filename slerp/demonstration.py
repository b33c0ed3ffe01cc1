"""The human demonstration: slot, object and end-object masks on human_start / human_end.

From depth (both human frames have it, measured or estimated):

* the depth of both frames has its holes filled from the nearest valid pixel and a 5x5 median;
* the end object is what came more than ``demo.depth_change_m`` nearer, the start object what went
  as much farther; each grows into the pixels next to it whose colour changed (after a global
  per-channel gain is removed) and that stand more than ``demo.stand_m`` above the table, except a
  cast shadow (darker with its chromaticity kept, and flat in depth);
* from a video, the tracker (``track.backend``, :mod:`slerp.track`) follows the object from the start
  to the end frame; a mask it gives there (``sam2``) is the end object;
* the slot: the start frame's tray cavity (a region inside the tray's outline lower than its top)
  that the end object lies in, as its convex hull; with no such cavity, a flat seat: the marked
  region under the end object's footprint (its end-frame points dropped onto the tray top, or the
  table), else that footprint. With a Slot-Net checkpoint, Slot-Net's slot on
  human_start is the slot only where depth found none (no end object on the tray, or no depth), and
  only when it agrees with the video: off the object's start place, mostly under the end object, and
  covering most of it (``demo.slotnet_on_end``). A depth cavity, seat or footprint is measured and
  wins; Slot-Net's agreement with it goes into the notes.
Each of the three masks can be given instead.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from slerp.geometry import project_points
from slerp.tabletop import Tabletop, cavities, convex_hull_mask, fill_holes, smooth_depth, tray_top_height
from slerp.types import within_distance

FOOTPRINT_ABOVE_M = 0.003  # the footprint is made of the object's points standing this far above the surface
SEAT_FOOTPRINT_RATIO = 1.8  # a seat region larger than the object's footprint x this has merged with a neighbour


@dataclass
class Demonstration:
    slot_mask: np.ndarray
    object_mask: np.ndarray
    end_object_mask: np.ndarray
    sources: dict[str, str]  # slot_mask: given | cavity | seat | footprint | slotnet; object masks: given | depth | a tracker
    slot_score: float | None = None
    notes: list[str] = field(default_factory=list)
    track: Any = None  # the video tracker's :class:`slerp.track.Track` (None without a video)


def largest_blob(mask: np.ndarray, min_px: int) -> np.ndarray:
    """The largest 8-connected component of ``mask`` with its holes filled; empty when under ``min_px``."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if count <= 1:
        return np.zeros_like(mask, dtype=bool)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[best, cv2.CC_STAT_AREA] < min_px:
        return np.zeros_like(mask, dtype=bool)
    return fill_holes(labels == best)


def colour_change(start: np.ndarray, end: np.ndarray, unchanged: np.ndarray, threshold: float,
                  shadow_spread: float) -> tuple[np.ndarray, np.ndarray]:
    """(changed, shadow), bool (H, W): pixels whose colour changed once a global per-channel gain (lighting)
    is removed, and those of them that only got darker with their chromaticity kept (a cast shadow: every
    channel falls by about one factor, the largest of the three ratios within ``shadow_spread`` x the smallest)."""
    s = start.astype(np.float32)
    e = end.astype(np.float32)
    keep = unchanged if unchanged.sum() > 100 else np.ones(unchanged.shape, bool)
    gain = (np.median(e[keep], axis=0) + 1.0) / (np.median(s[keep], axis=0) + 1.0)
    expected = s * gain
    changed = np.abs(e - expected).max(axis=2) > threshold
    ratio = (e[changed] + 4.0) / (expected[changed] + 4.0)  # only where the colour changed
    shadow = np.zeros_like(changed)
    shadow[changed] = (ratio.max(axis=1) < 1.0) & (ratio.max(axis=1) < shadow_spread * ratio.min(axis=1))
    return changed, shadow


def object_masks(start: np.ndarray, end: np.ndarray, start_depth: np.ndarray, end_depth: np.ndarray,
                 start_table: Tabletop, end_table: Tabletop, cfg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(start object, end object) from the depth difference and the colour change next to it; a cast
    shadow (darker, same chromaticity, no change in depth) does not grow them."""
    demo = cfg.demo
    change = smooth_depth(end_depth) - smooth_depth(start_depth)
    threshold = float(demo.depth_change_m)
    nearer, farther = change < -threshold, change > threshold
    colour, shadow = colour_change(start, end, np.abs(change) < 0.5 * threshold, float(demo.colour_threshold),
                                   float(demo.shadow_spread))
    colour &= ~(shadow & (np.abs(change) < float(demo.shadow_flat_m)))
    colour = cv2.morphologyEx(colour.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0
    min_px = int(demo.min_object_px)
    stand = float(demo.stand_m)
    out = []
    for core, other, table in ((farther, nearer, start_table), (nearer, farther, end_table)):
        blob = largest_blob(core & ~other, min_px)
        if not blob.any():
            out.append(blob)
            continue
        size = float(np.sqrt(blob.sum()))
        extra = colour & within_distance(blob, 0.25 * size + 2) & (table.height > stand) & ~within_distance(other & ~blob, 2)
        grown = cv2.morphologyEx((blob | extra).astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)) > 0
        count, labels = cv2.connectedComponents(grown.astype(np.uint8), connectivity=8)
        touching = np.unique(labels[blob & grown])
        out.append(fill_holes(np.isin(labels, touching[touching > 0])))
    return out[0], out[1]


def seat_footprint(table: Tabletop, end_object: np.ndarray, end_table: Tabletop | None = None) -> np.ndarray:
    """The end object's points (from ``end_table``, else ``table``) dropped onto ``table``'s tray top (the table
    without a tray), projected back into the image (convex hull)."""
    source = table if end_table is None else end_table
    points = source.points[end_object & source.valid].astype(np.float64)
    heights = source.plane.height(points)
    top = tray_top_height(table)
    standing = heights > top + FOOTPRINT_ABOVE_M  # pixels at the object's depth edges see the surface behind it
    if standing.sum() >= 3:
        points = points[standing]
    if len(points) < 3:
        return end_object.copy()
    dropped = source.plane.drop(points, top)
    pixels, in_front = project_points(dropped, table.intrinsics)
    h, w = end_object.shape
    mask = np.zeros((h, w), bool)
    cols = np.clip(np.rint(pixels[in_front, 0]).astype(np.int64), 0, w - 1)
    rows = np.clip(np.rint(pixels[in_front, 1]).astype(np.int64), 0, h - 1)
    mask[rows, cols] = True
    return convex_hull_mask(mask)


def slot_from_depth(table: Tabletop, end_object: np.ndarray, cfg: Any, start: np.ndarray | None = None,
                    end_table: Tabletop | None = None) -> tuple[np.ndarray, str]:
    """(slot mask, "cavity" | "seat" | "footprint" | "none") on the start frame: the cavity the end object lies in, or
    its seat: the marked tray-top region under its footprint (:mod:`slerp.seats`), else the footprint. The
    footprint drops the end object's points, lifted from ``end_table`` (the end frame, where it stands), onto
    the start frame's tray top."""
    if not end_object.any():
        return np.zeros_like(end_object), "none"
    demo = cfg.demo
    arrival = within_distance(end_object, 3)
    area = float(end_object.sum())
    best, best_overlap = None, 0.0
    for cavity in cavities(table, float(demo.cavity_gap_m), int(demo.min_object_px)):
        overlap = float((cavity & arrival).sum())
        if overlap > best_overlap and cavity.sum() < float(demo.max_slot_ratio) * area:
            best, best_overlap = cavity, overlap
    if best is not None and best_overlap > 0.3 * area:
        return best, "cavity"
    if table.tray is not None and not (end_object & table.tray.mask).any():
        return np.zeros_like(end_object), "none"
    footprint = seat_footprint(table, end_object, end_table)  # on the tray top, or on the table when seats lie on it
    if start is not None:
        from slerp.registration import gray_world
        from slerp.seats import best_overlap, lab_image, seat_regions

        regions = seat_regions(lab_image(gray_world(start)), table, footprint)
        index = best_overlap(regions, footprint)
        if index is not None and regions[index].sum() < min(float(demo.max_slot_ratio) * area, SEAT_FOOTPRINT_RATIO * footprint.sum()):
            return regions[index], "seat"
    return footprint, "footprint"  # no marked region of its own (or one merged with the surface's texture): the footprint


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = float((a | b).sum())
    return float((a & b).sum()) / union if union else 0.0


def check_slotnet(slotnet_mask: np.ndarray, depth_slot: np.ndarray, start_object: np.ndarray, end_object: np.ndarray,
                  notes: list[str], min_on_end: float = 0.5) -> bool:
    """True when Slot-Net's slot agrees with the video: less than 0.3 of it on the object's start place, and at
    least ``min_on_end`` of it under the end object, which it covers by as much (the end object lies in its slot)."""
    if not slotnet_mask.any():
        notes.append("slotnet: empty slot")
        return False
    on_start = float((slotnet_mask & start_object).sum()) / float(slotnet_mask.sum())
    on_end = float((slotnet_mask & end_object).sum()) / float(slotnet_mask.sum())
    end_covered = float((slotnet_mask & end_object).sum()) / max(float(end_object.sum()), 1.0)
    notes.append(f"slotnet: IoU {iou(slotnet_mask, depth_slot):.2f} with the depth slot, {on_start:.2f} of it on the "
                 f"start place, {on_end:.2f} on the end object, which it covers by {end_covered:.2f}")
    return on_start < 0.3 and on_end >= min_on_end and end_covered >= min_on_end


def choose_slot(depth_slot: np.ndarray, kind: str, slotnet_slot: np.ndarray, start_object: np.ndarray,
                end_object: np.ndarray, cfg: Any, notes: list[str]) -> tuple[np.ndarray, str]:
    """(the slot, its source) from the depth slot of ``kind`` and Slot-Net's: Slot-Net's only where depth found
    no slot and Slot-Net agrees with the video, or where ``demo.slot_from_depth`` is off."""
    agrees = check_slotnet(slotnet_slot, depth_slot, start_object, end_object, notes, float(cfg.demo.slotnet_on_end))
    if not cfg.demo.slot_from_depth or (agrees and kind == "none"):
        return slotnet_slot, "slotnet"
    return depth_slot, kind


def track_end_object(video: Any, object_mask: np.ndarray, end_object_mask: np.ndarray, cfg: Any,
                     notes: list[str]) -> tuple[Any, str]:
    """(the :class:`slerp.track.Track` of ``track.backend`` over the video or None, the tracker's name)."""
    from slerp.track import tracker_for

    tracker, reason = tracker_for(cfg)
    notes.append(reason)
    if video.video is None:
        notes.append("track: the reduced video frames are absent")
        return None, tracker.name
    track = tracker.track(video.video, video.start_frame, video.end_frame, object_mask, end_object_mask)
    notes.extend(track.notes)
    return track, tracker.name


def build_demonstration(start: np.ndarray, end: np.ndarray, cfg: Any, slot_mask: np.ndarray | None,
                        object_mask: np.ndarray | None, end_object_mask: np.ndarray | None, slotnet_model: Any = None,
                        depths: tuple[np.ndarray, np.ndarray] | None = None,
                        tables: tuple[Tabletop, Tabletop] | None = None, video: Any = None) -> Demonstration:
    """Fill in the masks that were not given (see the module docstring). ``video``: the human video's
    :class:`slerp.video_demo.VideoChoice`; its tracker (``track.backend``) follows the object from the
    start to the end frame, and a mask it gives on the end frame is the end object."""
    sources: dict[str, str] = {}
    notes: list[str] = []
    if (object_mask is None or end_object_mask is None) and (depths is None or tables is None):
        raise ValueError("the object masks need both human depths and tabletops")
    if object_mask is None or end_object_mask is None:
        start_object, end_object = object_masks(start, end, depths[0], depths[1], tables[0], tables[1], cfg)  # type: ignore[index]
    if object_mask is None:
        object_mask, sources["object_mask"] = start_object, "depth"
    else:
        sources["object_mask"] = "given"
    track = None
    if end_object_mask is None:
        end_object_mask, sources["end_object_mask"] = end_object, "depth"
        if video is not None:
            track, tracker = track_end_object(video, object_mask, end_object_mask, cfg, notes)
            if track is not None and track.end_mask is not None:
                end_object_mask, sources["end_object_mask"] = track.end_mask, tracker
    else:
        sources["end_object_mask"] = "given"
    slot_score = None
    if slot_mask is not None:
        sources["slot_mask"] = "given"
        return Demonstration(slot_mask, object_mask, end_object_mask, sources, None, notes, track)
    depth_slot, kind = np.zeros_like(end_object_mask), "none"
    if tables is not None and cfg.demo.slot_from_depth:
        depth_slot, kind = slot_from_depth(tables[0], end_object_mask, cfg, start, tables[1])
    slot_mask, sources["slot_mask"] = depth_slot, kind
    if slotnet_model is not None:
        from slerp.slot_model import predict_slot

        predicted, slot_score = predict_slot(slotnet_model, start, end, str(cfg.demo.slotnet_crop),
                                              str(cfg.demo.slotnet_refine))
        slot_mask, sources["slot_mask"] = choose_slot(depth_slot, kind, predicted, object_mask, end_object_mask, cfg, notes)
    return Demonstration(slot_mask, object_mask, end_object_mask, sources, slot_score, notes, track)
