"""``reid.backend=geometric``: re-identification in 3-D from the depth of both views (no weights).

Both views are lifted (:mod:`slerp.tabletop`). The object: every region standing on the robot
table except the tray (the largest footprint) and what stands inside the tray's outline is a
candidate, scored against the human object by height above the table, footprint in m², hue /
saturation histogram (after a grey-world white balance) and SIFT matches; the winner's mask grows
into the pixels more than ``reid.grow_height_m`` above the table near it, then is closed and its
holes filled. The slot: the tray is registered from the human to the robot view
(:func:`slerp.registration.register_thing`); the demonstrated slot's centre, carried across, picks
the robot cavity under it (or, for a flat seat, the slot's own carried pixels). The other cavities
of the same size that are empty in depth are the similar slots.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache
from typing import Any, Callable, ClassVar, Generic, Iterable, Iterator, TypeVar

import cv2
import numpy as np

from slerp.features import match_descriptors, sift_features
from slerp.geometry import apply_transform, lift_mask, project_points, projected_mask
from slerp.registration import View, fixture_turns
from slerp.reid.occupants import OccupantCheck, first_free, with_occupants
from slerp.seats import (
    ACROSS_TOLERANCE,
    WIDE_ACROSS_TOLERANCE,
    SlotShape,
    best_overlap,
    comparable_labs,
    lab_image,
    layout_extent,
    matching_seats,
    pad_cluster,
    pads_within,
    seat_colour,
    seat_regions,
    seats_of_any_colour,
    slot_shape,
    tray_top_mask,
    with_edge,
    with_lost_part,
)
from slerp.tabletop import (
    Region,
    Tabletop,
    cavities,
    convex_hull_mask,
    depth_edges,
    fill_holes,
    footprint_area,
    tray_outline,
    tray_top_height,
)
from slerp.types import Reidentification, SlotCandidate, mask_box, within_distance

T = TypeVar("T")


def hue_saturation_histogram(balanced: np.ndarray, mask: np.ndarray, spread: int = 0) -> np.ndarray:
    """The normalised 18 x 8 hue / saturation histogram of a white-balanced RGB image under ``mask``; with
    ``spread``, each bin also counts for its neighbours up to ``spread`` bins away (hue wraps around), so a light
    change that shifts hue by a bin or saturation by a few still overlaps."""
    hsv = cv2.cvtColor(balanced, cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1], mask.astype(np.uint8), [18, 8], [0, 180, 0, 256])
    for _ in range(spread):
        hist = 0.5 * hist + 0.25 * (np.roll(hist, 1, axis=0) + np.roll(hist, -1, axis=0))
        padded = np.pad(hist, ((0, 0), (1, 1)), mode="edge")
        hist = (0.5 * hist + 0.25 * (padded[:, :-2] + padded[:, 2:])).astype(np.float32)
    return cv2.normalize(hist.astype(np.float32), None, 1.0, 0.0, cv2.NORM_L1)


def describe(view: View, mask: np.ndarray, colour_spread: int = 0) -> dict[str, Any]:
    """Height (m), footprint (m²), colour histogram and SIFT descriptors of the thing under ``mask``. The
    footprint leaves out pixels at depth jumps, as the robot view's regions do (their depth mixes the object's
    with the table's behind it)."""
    tabletop = view.tabletop
    stand = mask & tabletop.valid & (tabletop.height > 0.005)
    heights = tabletop.height[stand]
    inner = stand & ~depth_edges(tabletop.depth)
    coords = tabletop.plane_coordinates(inner if inner.sum() >= 3 else stand)
    box = mask_box(mask, 0.1)
    if box is None:
        return {"height": 0.0, "footprint": 0.0, "hist": hue_saturation_histogram(view.balanced, mask, colour_spread),
                "sift": np.zeros((0, 128), np.float32)}
    x0, y0, x1, y1 = box
    crop = mask[y0:y1, x0:x1]
    _, descriptors = sift_features(view.image[y0:y1, x0:x1], mask=crop, max_features=500)
    return {"height": float(np.percentile(heights, 95)) if heights.size else 0.0, "footprint": footprint_area(coords),
            "hist": hue_saturation_histogram(view.balanced[y0:y1, x0:x1], crop, colour_spread), "sift": descriptors}


def candidate_score(human: dict[str, Any], robot: dict[str, Any], ratio: float) -> tuple[float, dict[str, float]]:
    """Similarity in [0, 1] of two descriptions, and its parts."""
    height = float(np.exp(-abs(human["height"] - robot["height"]) / (0.2 * human["height"] + 0.004)))
    area = float(np.exp(-abs(np.log((human["footprint"] + 1e-6) / (robot["footprint"] + 1e-6))) / 0.4))
    colour = float(cv2.compareHist(human["hist"], robot["hist"], cv2.HISTCMP_INTERSECT))
    pairs, _ = match_descriptors(human["sift"], robot["sift"], ratio, True)
    sift = min(1.0, len(pairs) / 15.0)
    parts = {"height": height, "footprint": area, "colour": colour, "sift": sift}
    return 0.3 * height + 0.3 * area + 0.3 * colour + 0.1 * sift, parts


def grow_mask(tabletop: Tabletop, seed: np.ndarray, others: np.ndarray, grow_height_m: float) -> np.ndarray:
    """The seed grown into nearby pixels standing on the table, then closed with its holes filled."""
    size = float(np.sqrt(max(int(seed.sum()), 1)))
    near = within_distance(seed, 0.12 * size + 3)
    grown = seed | (near & (tabletop.height > grow_height_m) & ~others)
    grown = cv2.morphologyEx(grown.astype(np.uint8), cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))) > 0
    return fill_holes(grown) & (near | seed)


def dropped_pixels(tabletop: Tabletop, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """(rows, cols) of the points under ``mask`` dropped onto the table plane and projected (those landing in the
    image), and how many points there were: where a thing stands, whatever its height does to where it shows."""
    points = tabletop.points[mask & tabletop.valid].astype(np.float64)
    dropped = tabletop.plane.drop(points)
    pixels, in_front = project_points(dropped, tabletop.intrinsics) if len(points) else (np.zeros((0, 2)), np.zeros(0, bool))
    cols, rows = np.rint(pixels[:, 0]).astype(np.int64), np.rint(pixels[:, 1]).astype(np.int64)
    h, w = mask.shape
    inside = in_front & (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    return rows[inside], cols[inside], len(points)


def tray_footprint(tabletop: Tabletop) -> np.ndarray:
    """bool (H, W): the tray's footprint on the table, as seen (the hull of its points dropped onto the plane)."""
    footprint = np.zeros(tabletop.depth.shape, bool)
    if tabletop.tray is not None:
        rows, cols, _ = dropped_pixels(tabletop, tabletop.tray.mask)
        footprint[rows, cols] = True
    return convex_hull_mask(footprint) if footprint.any() else footprint


def object_candidates(tabletop: Tabletop) -> list[Region]:
    """Regions on the table: not the tray, not standing inside its outline. A tall box standing in a slot, seen from
    the side, shows mostly outside the tray's outline in the image while its base stands inside the tray: judged by
    the image alone it became a candidate (other slots occupied, its size is the object's: both fit a slot)."""
    outline, footprint = tray_outline(tabletop), tray_footprint(tabletop)
    out = []
    for region in tabletop.objects:
        if (region.mask & outline).sum() >= 0.5 * region.mask.sum():
            continue
        rows, cols, count = dropped_pixels(tabletop, region.mask)
        if footprint[rows, cols].sum() < 0.5 * max(count, 1):
            out.append(region)
    return out


OBJECT_ON_SEAT_SHARE = 0.2  # a seat whose hull the robot's object covers this much is where the object stands


def empty_in_depth(tabletop: Tabletop, mask: np.ndarray, clearance_m: float = 0.005, max_share: float = 0.3) -> bool:
    """True when under ``max_share`` of ``mask``'s pixels stand more than ``clearance_m`` above the tray top (a box
    standing in a slot fills most of it). A seat's surface lies at the top: the default (5 mm above it, 30 %)
    serves seats and any slot; a cavity's floor lies below the top, so :meth:`GeometricReid.slot_is_empty`
    asks the same with a negative clearance (half a cavity gap below the top, 15 %), which also finds a box
    lower than the tray's walls."""
    if not mask.any():
        return False
    return float((tabletop.height[mask] > tray_top_height(tabletop) + clearance_m).mean()) < max_share


def slot_on_tray(tabletop: Tabletop, slot_mask: np.ndarray, share: float = 0.5) -> bool:
    """Whether ``share`` of the slot lies within 3 px of the tray's outline: where the seats lie on the table, a
    wide flat box (a distractor) passes for a tray, and its turns say nothing about the slot."""
    return float((slot_mask & within_distance(tray_outline(tabletop), 3)).sum()) >= share * max(float(slot_mask.sum()), 1.0)


def seat_is_free(table: Tabletop, seat: np.ndarray, object_mask: np.ndarray) -> bool:
    """Nothing stands on the flat seat, judged over its convex hull (:func:`empty_in_depth`): a seat's pixels come
    without those of a box or of the robot's object standing on it, which the hull takes back in; and the object
    covers under OBJECT_ON_SEAT_SHARE of the hull."""
    hull = convex_hull_mask(seat)
    if not empty_in_depth(table, hull | seat):
        return False
    return float((hull & object_mask).sum()) < OBJECT_ON_SEAT_SHARE * max(float(hull.sum()), 1.0)


def similar_free_seats(table: Tabletop, seats: list[np.ndarray], index: int, object_mask: np.ndarray) -> list[SlotCandidate]:
    """The seats other than ``seats[index]`` of 0.6-1.6x its pixel area that are free (:func:`seat_is_free`)."""
    area = float(seats[index].sum())
    return [SlotCandidate(seat, 1.0) for k, seat in enumerate(seats)
            if k != index and 0.6 * area <= seat.sum() <= 1.6 * area and seat_is_free(table, seat, object_mask)]


def robot_cavities(table: Tabletop, object_mask: np.ndarray, gap_m: float, min_px: int, expected_m2: float = 0.0) -> list[np.ndarray]:
    """The robot tray's cavities less the object mask, without slivers beside a box standing in a cavity; one far
    larger than ``expected_m2`` (the demonstrated slot's footprint) is split (:func:`slerp.tabletop.cavities`)."""
    found = [c & ~object_mask for c in cavities(table, gap_m, min_px, expected_m2=expected_m2)]
    if found:
        typical = float(np.median([c.sum() for c in found]))
        found = [c for c in found if c.sum() >= 0.3 * typical]
    return found


class GeometricReid:
    name: ClassVar[str] = "geometric"
    priority: ClassVar[int] = 20
    auto: ClassVar[bool] = True
    uses_depth: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "table plane, objects and tray cavities from depth (no weights)"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg.reid

    def find_object(self, human: View, human_mask: np.ndarray, robot: View) -> tuple[np.ndarray, float, str]:
        shape = robot.image.shape[:2]
        candidates = object_candidates(robot.tabletop)
        if not candidates or not human_mask.any():
            return np.zeros(shape, bool), 0.0, f"object: {len(candidates)} candidate regions on the robot table"
        spread = int(self.cfg.colour_spread)
        wanted = describe(human, human_mask, spread)
        scored = []
        for region in candidates:
            score, parts = candidate_score(wanted, describe(robot, region.mask, spread), float(self.cfg.ratio))
            scored.append((score, parts, region))
        scored.sort(key=lambda s: -s[0])
        score, parts, winner = scored[0]
        others = np.zeros(shape, bool)
        for region in robot.tabletop.regions:
            if region is not winner:
                others |= region.mask
        mask = grow_mask(robot.tabletop, winner.mask, others, float(self.cfg.grow_height_m))
        detail = ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
        return mask, score, f"object: best of {len(candidates)} regions, score {score:.3f} ({detail})"

    def reidentify_rgbd(self, human: View, human_object_mask: np.ndarray, human_slot_mask: np.ndarray,
                        robot: View) -> Reidentification:
        object_mask, object_score, note = self.find_object(human, human_object_mask, robot)
        notes = [note]
        shape = robot.image.shape[:2]
        slot_mask, slot_score, tray_transform = np.zeros(shape, bool), 0.0, None
        human_tray, robot_tray = human.tabletop.tray, robot.tabletop.tray
        if not human_slot_mask.any():
            notes.append("slot: the human slot mask is empty")
            return Reidentification(object_mask, slot_mask, object_score, slot_score, notes)
        if human_tray is not None and robot_tray is not None and not slot_on_tray(human.tabletop, human_slot_mask):
            # a wide flat box passed for the tray, and the seats lie on the table: register them as pads
            human, robot = (replace(view, tabletop=view.tabletop.without_tray()) for view in (human, robot))
            human_tray = robot_tray = None
        if human_tray is None or robot_tray is None:
            found = self.find_pads(human, human_slot_mask, robot, object_mask, human_object_mask)
            if found is None:
                notes.append("slot: no tray in one of the views, and no seats of the slot's colour on the table")
                return Reidentification(object_mask, slot_mask, object_score, slot_score, notes)
            slot_mask, similar, transform, note = found
            notes.append(note)
            return Reidentification(object_mask, slot_mask, object_score, 0.5, notes, similar, transform)
        human_tray_mask = tray_outline(human.tabletop) & ~within_distance(human_object_mask, 3)
        tops = (tray_top_height(human.tabletop), tray_top_height(robot.tabletop))
        turns = fixture_turns(human, human_tray_mask, robot, tray_outline(robot.tabletop), tops)
        if not turns:
            notes.append("tray: no frame in one of the views")
            return Reidentification(object_mask, slot_mask, object_score, slot_score, notes)
        # boxes standing in the tray's slots usually stay where they are: a turn that carries them onto the
        # robot view's standing boxes gains up to OCCUPANT_WEIGHT
        slot_area_m2 = slot_shape(human.tabletop, human_slot_mask).area_m2
        found = robot_cavities(robot.tabletop, object_mask, float(self.cfg.cavity_gap_m), int(self.cfg.min_slot_px), slot_area_m2)
        filled = self.filled(human, human_object_mask, human_slot_mask, slot_area_m2, robot, found)
        scored_turns, ranked = with_occupants(turns, OccupantCheck(human, robot, human_object_mask, filled=filled))
        robot_lab = lab_image(robot.balanced)
        seats = cache(lambda: self.human_seats(human, human_slot_mask, robot, robot_lab))  # only a seat tray needs them, once

        def attempt(transform: np.ndarray) -> tuple[tuple[np.ndarray, list[SlotCandidate] | None, str], bool]:
            slot, similar, slot_note = self.find_slots(human, human_slot_mask, robot, transform, object_mask, found, robot_lab, seats)
            cavity = any(slot is c for c in found)  # find_slots hands back the robot cavity itself
            free = similar is not None and (self.slot_is_empty(robot.tabletop, slot) if cavity
                                            else seat_is_free(robot.tabletop, slot, object_mask))
            return (slot, similar, slot_note), free

        rank, score, tray_transform, which, (slot_mask, similar, slot_note) = first_free(ranked, attempt)
        notes.append(f"tray: human->robot by {which} (hypothesis {rank + 1} of {len(ranked)}), score {score:.3f}")
        notes.append(slot_note)
        return Reidentification(object_mask, slot_mask, object_score, max(score, 0.0) / 3.0, notes, similar, tray_transform,
                                scored_turns)

    def filled(self, human: View, human_object_mask: np.ndarray, human_slot_mask: np.ndarray, slot_area_m2: float,
               robot: View, robot_found: list[np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """The cavities with something in them (:meth:`slot_is_empty`) in the human view (not the demonstrated slot,
        of footprint ``slot_area_m2``) and among the robot's ``robot_found``."""
        human_found = robot_cavities(human.tabletop, human_object_mask, float(self.cfg.cavity_gap_m), int(self.cfg.min_slot_px),
                                     slot_area_m2)
        human_filled = [c for c in human_found
                        if (c & human_slot_mask).sum() < 0.3 * c.sum() and not self.slot_is_empty(human.tabletop, c)]
        return human_filled, [c for c in robot_found if not self.slot_is_empty(robot.tabletop, c)]

    def slot_is_empty(self, table: Tabletop, slot: np.ndarray) -> bool:
        """Nothing stands in the cavity: under 15 % of its pixels reach half a cavity gap below the tray top."""
        return empty_in_depth(table, slot, -0.5 * float(self.cfg.cavity_gap_m), 0.15)

    def find_slots(self, human: View, human_slot_mask: np.ndarray, robot: View, tray_transform: np.ndarray,
                   object_mask: np.ndarray, found: list[np.ndarray], robot_lab: np.ndarray,
                   seats: Callable[[], Iterable[HumanSeat]]) -> tuple[np.ndarray, list[SlotCandidate] | None, str]:
        """The demonstrated slot in the robot view and the similar empty cavities (None for a flat seat); ``found``: the
        robot cavities (:func:`robot_cavities`), ``robot_lab``: its Lab image, ``seats``: the human slot's
        :meth:`human_seats`, computed on first use."""
        cfg = self.cfg
        robot_tt = robot.tabletop
        carried_points = apply_transform(tray_transform, lift_mask(human_slot_mask, human.tabletop.depth, human.tabletop.intrinsics))
        carried = convex_hull_mask(projected_mask(carried_points, robot_tt.intrinsics, object_mask.shape))
        if not carried.any():
            return carried, None, "slot: the carried human slot leaves the robot view"
        shared = [float((c & carried).sum()) for c in found]
        overlaps = [a / float(min(c.sum(), carried.sum())) for a, c in zip(shared, found, strict=True)]
        best = int(np.argmax(shared)) if found else -1
        if best < 0 or overlaps[best] < 0.3:
            return self.find_seats(seats(), robot, carried, object_mask, len(found), robot_lab)
        slot = found[best]
        area = float(slot.sum())
        top = tray_top_height(robot_tt)
        similar = []
        for index, cavity in enumerate(found):
            if index == best or not 0.6 * area <= cavity.sum() <= 1.6 * area:
                continue
            if not self.slot_is_empty(robot_tt, cavity):
                continue  # something stands in it: occupied
            standing = float((robot_tt.height[cavity] > top - 0.5 * float(cfg.cavity_gap_m)).mean())
            similar.append(SlotCandidate(cavity, 1.0 - standing))
        note = f"slot: cavity {best} of {len(found)} under the carried slot (overlap {overlaps[best]:.2f}); {len(similar)} similar empty"
        return slot, similar, note


    def human_seats(self, human: View, human_slot_mask: np.ndarray, robot: View,
                    robot_lab: np.ndarray | None = None) -> Lazy[HumanSeat]:
        """The human slot as a seat, once per model of the light change (:func:`slerp.seats.comparable_labs`), the
        likelier first, each worked out when first asked for; none when it looks like the surface around it. Its
        colour is the median over the human view's seats of the slot's own colour and shape (a shadow on the slot
        itself does not set it). ``robot_lab``: the robot view's own Lab image, when already known."""
        top = tray_top_mask(human.tabletop, 0.005)
        shape = slot_shape(human.tabletop, human_slot_mask, on_surface=True)
        own_labs = (lab_image(human.balanced), lab_image(robot.balanced) if robot_lab is None else robot_lab)

        def each() -> Iterator[HumanSeat]:
            for human_compared, robot_compared in comparable_labs(human, robot, own_labs):
                colour = seat_colour(human_compared, top, human_slot_mask, SEAT_CONTRAST)
                if colour is None:
                    continue
                pads = matching_seats(human_compared, human.tabletop, colour, shape, own_labs[0])
                if pads:
                    colour = np.median(human_compared[np.logical_or.reduce(pads) & top], axis=0)
                yield HumanSeat(robot_compared, own_labs[1], colour, shape, pads)

        return Lazy(each())

    def find_pads(self, human: View, human_slot_mask: np.ndarray, robot: View, object_mask: np.ndarray,
                  human_object_mask: np.ndarray) -> tuple[np.ndarray, list[SlotCandidate], np.ndarray, str] | None:
        """Seats lying on the table (no tray): the pads of the slot's colour and size in each view are registered as
        one rigid set (its turns ranked as a tray's, :func:`with_occupants`, :func:`first_free`); the carried slot
        picks its robot pad; the other empty pads are the similar slots."""
        layout = self.pad_layouts(human, human_slot_mask, robot, object_mask)
        if layout is None:
            return None
        pads_h, pads_r, seat = layout
        union_h, union_r = np.logical_or.reduce(pads_h), np.logical_or.reduce(pads_r)
        tops = (float(np.median(human.tabletop.height[union_h])), float(np.median(robot.tabletop.height[union_r])))
        turns = fixture_turns(human, union_h, robot, union_r, tops)
        if not turns:
            return None
        # as on a tray: boxes standing on the seats stay, and the demonstrated seat is free
        areas = (within_distance(convex_hull_mask(union_h), 3), within_distance(convex_hull_mask(union_r), 3))
        _, ranked = with_occupants(turns, OccupantCheck(human, robot, human_object_mask, areas))
        human_points = lift_mask(human_slot_mask, human.tabletop.depth, human.tabletop.intrinsics)

        def attempt(transform: np.ndarray) -> tuple[tuple[np.ndarray, int | None], bool]:
            carried = convex_hull_mask(projected_mask(apply_transform(transform, human_points), robot.tabletop.intrinsics,
                                                      object_mask.shape))
            index = nearest_seat(pads_r, carried)
            return (carried, index), index is not None and seat_is_free(robot.tabletop, pads_r[index], object_mask)

        rank, score, transform, which, (carried, index) = first_free(ranked, attempt)
        if index is None:
            return carried, [], transform, f"slot: seats on the table registered by {which}, none under the carried slot"
        pads_r = in_full(seat, robot.tabletop, pads_r, object_mask)
        slot = pads_r[index]
        similar = similar_free_seats(robot.tabletop, pads_r, index, object_mask)
        return slot, similar, transform, (f"slot: seat {index} of {len(pads_r)} on the table (registered by {which}, hypothesis "
                                          f"{rank + 1} of {len(ranked)}, score {score:.3f}); {len(similar)} similar empty")

    def pad_layouts(self, human: View, human_slot_mask: np.ndarray, robot: View,
                    object_mask: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray], HumanSeat] | None:
        """The human layout's pads and the robot's (within its extent), and the light model's seat that found them, or
        None. Of the light models, the one that finds the most robot pads (the likelier first on a tie: one that finds
        only some registers the layout by a part of it); where none finds any, a wider colour tolerance, then the robot
        surface's own colours (:func:`slerp.seats.seats_of_any_colour`); the layout and the pads' shape still have to
        match."""
        layouts: list[tuple[list[np.ndarray], list[np.ndarray], HumanSeat]] = []
        seats = self.human_seats(human, human_slot_mask, robot)
        humans: dict[int, tuple[list[np.ndarray], float]] = {}  # each model's human layout and its extent (m)

        def human_layout(index: int, seat: HumanSeat) -> tuple[list[np.ndarray], float]:
            if index not in humans:
                pads_h = pad_cluster(human.tabletop, seat.pads, seat.shape, best_overlap(seat.pads, human_slot_mask))
                humans[index] = (pads_h, layout_extent(human.tabletop, pads_h, seat.shape) * LAYOUT_SLACK)
            return humans[index]

        for tolerance in (ACROSS_TOLERANCE, WIDE_ACROSS_TOLERANCE):
            for index, seat in enumerate(seats):
                pads_h, extent = human_layout(index, seat)
                pads_r = pads_within(robot.tabletop, seat.in_robot(robot.tabletop, object_mask, tolerance), extent)
                if pads_h and pads_r:
                    layouts.append((pads_h, pads_r, seat))
                    if len(pads_r) >= len(pads_h):
                        break
            if layouts:
                return max(layouts, key=lambda layout: len(layout[1]))
        first = next(iter(seats), None)
        if first is None or not human_layout(0, first)[0]:
            return None
        pads_h, extent = human_layout(0, first)
        found = seats_of_any_colour(first.robot_own_lab, robot.tabletop, first.colour, first.shape)
        pads_r = pads_within(robot.tabletop, [r & ~object_mask for r in found], extent)
        return (pads_h, pads_r, first) if pads_r else None

    def find_seats(self, seats: Iterable[HumanSeat], robot: View, carried: np.ndarray, object_mask: np.ndarray,
                   cavity_count: int, robot_lab: np.ndarray) -> tuple[np.ndarray, list[SlotCandidate] | None, str]:
        """A flat seat: the robot tray's seats of the human slot's colour and size (``seats``, :meth:`human_seats`),
        the one under (or next to) the carried slot and the other empty ones; else the marked tray-top region of the
        colour under the carried slot; without either, the carried slot itself (similar seats then come from the
        slots stage)."""
        regions: list[np.ndarray] = []
        index = None
        for seat in seats:
            regions = seat.in_robot(robot.tabletop, object_mask)
            index = nearest_seat(regions, carried)
            if index is not None:
                regions = in_full(seat, robot.tabletop, regions, object_mask)
                break
        how = "of the slot's colour"
        if index is None:
            regions = [r & ~object_mask for r in seat_regions(robot_lab, robot.tabletop, carried)]
            index = best_overlap(regions, carried)
            how = "marked"
        if index is None:
            return carried, None, f"slot: no robot cavity ({cavity_count}) or marked seat under the carried slot: the carried slot"
        slot = regions[index]
        similar = similar_free_seats(robot.tabletop, regions, index, object_mask)
        return slot, similar, f"slot: seat {index} of {len(regions)} ({how}) under the carried slot; {len(similar)} similar empty"


class Lazy(Generic[T]):
    """The items of an iterator, each worked out when first asked for and kept: iterated again, the kept ones first."""

    def __init__(self, items: Iterator[T]) -> None:
        self._items = items
        self._kept: list[T] = []

    def __iter__(self) -> Iterator[T]:
        yield from self._kept
        for item in self._items:
            self._kept.append(item)
            yield item

    def __getitem__(self, index: int) -> T:
        for count, item in enumerate(self):
            if count == index:
                return item
        raise IndexError(index)


@dataclass
class HumanSeat:
    """The demonstrated slot as a flat seat: the robot view's Lab image comparable with the human's
    (:func:`slerp.seats.comparable_labs`), the seat colour in it, the slot's footprint shape, the human seats."""

    robot_lab: np.ndarray
    robot_own_lab: np.ndarray  # the robot view's own Lab image, in which its seats' outlines are drawn
    colour: np.ndarray
    shape: SlotShape
    pads: list[np.ndarray]

    def in_robot(self, table: Tabletop, object_mask: np.ndarray, across_tolerance: float = ACROSS_TOLERANCE) -> list[np.ndarray]:
        """The robot view's seats of this colour and shape, less the object's pixels."""
        return [r & ~object_mask for r in matching_seats(self.robot_lab, table, self.colour, self.shape, self.robot_own_lab,
                                                          across_tolerance=across_tolerance)]


def in_full(seat: HumanSeat, table: Tabletop, regions: list[np.ndarray], object_mask: np.ndarray) -> list[np.ndarray]:
    """The robot view's ``regions`` of ``seat`` with the parts their colour regions lost, in shade or read above the
    tray top (:func:`slerp.seats.with_lost_part`, over the top of a raised seat), and their edges
    (:func:`slerp.seats.with_edge`), less the object's pixels: the seats a placement goes to, as whole as their
    outline."""
    top = tray_top_mask(table, 0.005, raised=True)
    return [with_edge(seat.robot_own_lab, top, with_lost_part(seat.robot_own_lab, table, top, region, seat.shape)) & ~object_mask
            for region in regions]


LAYOUT_SLACK = 1.2  # the robot's pads of one layout lie within its human extent, with this slack for noise
SEAT_CONTRAST = 12.0  # Lab distance from the surface around it that makes the human slot a marked seat


def nearest_seat(regions: list[np.ndarray], carried: np.ndarray) -> int | None:
    """Index of the seat sharing the most pixels with the carried slot; with none shared, the seat whose centre lies
    nearest the carried slot's, when within the carried slot's side (a registration a little off); else None."""
    index = best_overlap(regions, carried)
    if index is not None or not regions or not carried.any():
        return index
    centre = np.argwhere(carried).mean(axis=0)
    distances = [float(np.linalg.norm(np.argwhere(r).mean(axis=0) - centre)) if r.any() else np.inf for r in regions]
    best = int(np.argmin(distances))
    return best if distances[best] <= np.sqrt(float(carried.sum())) else None


BACKEND = GeometricReid
