"""Tray turns and what stands in the slots: the boxes standing in a tray's slots (or on seats) usually stay where
they are between the views, so a turn that carries the human view's boxes onto the robot view's, of about their
size, one each with none left over in either view, gains a bonus (:class:`OccupantCheck`, :func:`with_occupants`); where
no turn lines them all up some boxes moved, and only a turn lining up two or more of those that stayed, more than any
other turn, gains it. The demonstrated slot is free in the robot view, so of the turns scoring near the best the first
whose slot is free is taken (:func:`first_free`)."""
from __future__ import annotations

from typing import Any, Callable

import cv2
import numpy as np

from slerp.geometry import apply_transform, project_points
from slerp.registration import TurnScore, View
from slerp.tabletop import Region, Tabletop, tray_outline, tray_top_height
from slerp.types import within_distance

SYMMETRY_MARGIN = 1.0  # tray hypotheses scoring within this of the best are checked for a free slot (the demonstrated one is)
OCCUPANT_WEIGHT = 0.5
PARTIAL_LINE_UP = 2  # boxes a turn must line up, more than any other turn, for the bonus when others are left over
# a box in a slot stands this far above the tray's top, as an object stands above the table (reid.object_height_m);
# seats stand 1.5-4 mm above their board, whose top's noise adds a few mm more
OCCUPANT_ABOVE_TOP_M = 0.01
OCCUPANT_HEIGHT_SHARE = 0.25  # a box carried onto a robot box matches it when their heights differ by no more
OCCUPANT_FOOTPRINT_LOG = 0.7  # ... and their footprints by no more than this factor's log (about 2x)


def occupants(table: Tabletop, exclude: np.ndarray, area: np.ndarray | None = None) -> list[Region]:
    """Regions standing inside ``area`` (default the tray's outline: boxes in its slots) higher than the tray's top by
    more than OCCUPANT_ABOVE_TOP_M, except those touching ``exclude``. A region no higher is a piece of the tray itself
    (the seats on a board, or its top where the depth is noisy, break into dozens of pieces), not a box: such pieces
    landed on one another, or on the other view's boxes, under a wrong turn as often as under the right one."""
    outline = tray_outline(table) if area is None else area
    lowest = tray_top_height(table) + OCCUPANT_ABOVE_TOP_M
    return [r for r in table.objects if (r.mask & outline).sum() >= 0.5 * r.mask.sum() and not (r.mask & exclude).any()
            and r.height_m > lowest]


class OccupantCheck:
    """The human tray's standing boxes (their centres, heights and footprints) and the robot tray's (a mask and each
    pixel's box), found once per scene; :meth:`bonus` scores one tray hypothesis. ``areas``: where each view's
    occupants stand (default the tray outlines; seats on the table: their layout's hull)."""

    sizes: np.ndarray | None = None  # (N, 2): each human box's height (m) and footprint (m²); None: any robot box will do
    target_labels: np.ndarray | None = None  # int32 (H, W): 1 + the index of the robot box over ``target``, else 0
    target_sizes: np.ndarray | None = None  # (M, 2): each robot box's height and footprint

    def __init__(self, human: View, robot: View, human_object_mask: np.ndarray,
                 areas: tuple[np.ndarray, np.ndarray] | None = None,
                 filled: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])) -> None:
        human_area, robot_area = (None, None) if areas is None else areas
        standing = occupants(human.tabletop, within_distance(human_object_mask, 2), human_area)
        # ``filled``: each view's cavities with something in them; one no standing box covers is an occupant too,
        # of no known size (a box lower than the walls is no region of its own)
        covered = np.logical_or.reduce([r.mask for r in standing]) if standing else np.zeros(human_object_mask.shape, bool)
        masks = [r.mask for r in standing] + [c for c in filled[0] if not (c & covered).any()]
        self.centres = np.array([human.tabletop.points[m].astype(np.float64).mean(axis=0) for m in masks]).reshape(-1, 3)
        self.sizes = np.array([(r.height_m, r.footprint_m2) for r in standing] + [(np.nan, np.nan)] * (len(masks) - len(standing)),
                              np.float64).reshape(-1, 2)
        boxes = occupants(robot.tabletop, np.zeros(robot.image.shape[:2], bool), robot_area)
        labels = np.zeros(robot.image.shape[:2], np.uint8)
        for index, region in enumerate(boxes[:254]):
            labels[region.mask] = index + 1
        sizes = [(r.height_m, r.footprint_m2) for r in boxes[:254]]
        for cavity in filled[1]:
            if not (labels[cavity] > 0).any() and len(sizes) < 254:
                sizes.append((np.nan, np.nan))
                labels[cavity] = len(sizes)
        self.target_labels = cv2.dilate(labels, np.ones((7, 7), np.uint8)).astype(np.int32)  # a 3-pixel margin
        self.target_sizes = np.array(sizes, np.float64).reshape(-1, 2)
        self.target = self.target_labels > 0
        self.intrinsics = robot.tabletop.intrinsics

    def landings(self, transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each human box carried by ``transform``: whether it lands on a robot box of about its height and
        footprint (a half turn that swaps a tall and a low box, or a wide and a thin one, lands on none), and that
        robot box's label (1-based; 0 where it lands on none)."""
        pixels, in_front = project_points(apply_transform(transform, self.centres), self.intrinsics)
        h, w = self.target.shape
        cols, rows = np.rint(pixels[:, 0]).astype(np.int64), np.rint(pixels[:, 1]).astype(np.int64)
        inside = in_front & (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
        hits = inside.copy()
        hits[inside] = self.target[rows[inside], cols[inside]]
        labels = np.zeros(len(self.centres), np.int64)
        if self.target_labels is not None:
            labels[inside] = self.target_labels[rows[inside], cols[inside]]
        if self.sizes is not None and self.target_sizes is not None and len(self.target_sizes):
            wanted = self.sizes[inside]
            found = self.target_sizes[np.maximum(labels[inside] - 1, 0)]
            unknown = np.isnan(found[:, 0]) | np.isnan(wanted[:, 0])  # a filled cavity: any box will do
            with np.errstate(invalid="ignore"):
                alike = unknown | ((np.abs(found[:, 0] - wanted[:, 0]) <= OCCUPANT_HEIGHT_SHARE * wanted[:, 0] + 0.005) & (
                    np.abs(np.log((found[:, 1] + 1e-6) / (wanted[:, 1] + 1e-6))) <= OCCUPANT_FOOTPRINT_LOG))
            hits[inside] &= alike
        return hits, np.where(hits, labels, 0)

    def agreement(self, transform: np.ndarray) -> float:
        """Share of the human boxes that ``transform`` carries onto a robot box of about their height and footprint
        (0 when the human tray holds none)."""
        if not len(self.centres):
            return 0.0
        return float(self.landings(transform)[0].mean())

    def correspondence(self, transform: np.ndarray) -> int:
        """How many boxes ``transform`` lines up when the occupancy stayed as it was under it: every human box lands on
        an alike robot box and every robot box is landed on (one each); 0 when any box of either view is left over.
        A turn that lines up only some shows that the boxes moved (other slots occupied), and then where they stand
        says nothing about the turn: such partial agreements favoured a wrong turn as often as the right one."""
        robot_boxes = 0 if self.target_sizes is None else len(self.target_sizes)
        if not len(self.centres) or len(self.centres) != robot_boxes:
            return 0
        hits, labels = self.landings(transform)
        return len(self.centres) if hits.all() and len(set(labels.tolist())) == robot_boxes else 0

    def lined_up(self, transform: np.ndarray) -> int:
        """How many robot boxes ``transform`` carries an alike human box onto, one each, whatever else is left over."""
        hits, labels = self.landings(transform)
        return len(set(labels[hits].tolist()))

    def bonus(self, transform: np.ndarray) -> float:
        """OCCUPANT_WEIGHT for two or more boxes lined up (:meth:`correspondence`), half of it for one: a wrong turn
        lines up a single box by chance far more often (a small tray, one box in each view) than two."""
        return OCCUPANT_WEIGHT * min(self.correspondence(transform), 2) / 2.0


Ranked = list[tuple[float, np.ndarray, str]]  # (score, transform, name) of each turn, best first


def with_occupants(turns: list[TurnScore], check: OccupantCheck) -> tuple[list[tuple[float, TurnScore]], Ranked]:
    """Each turn's standing-box bonus (:meth:`OccupantCheck.bonus`; the whole weight also for the one turn that lines
    up more boxes than any other, PARTIAL_LINE_UP or more: other slots were occupied or emptied, and the boxes that
    stayed still line up under the right turn, two or more of them seldom under a wrong one), and (score + bonus,
    transform, name) of every turn, best first."""
    bonuses = [check.bonus(t.transform) for t in turns]
    lined = [check.lined_up(t.transform) for t in turns]
    most = max(lined, default=0)
    if most >= PARTIAL_LINE_UP and lined.count(most) == 1:
        bonuses[lined.index(most)] = max(bonuses[lined.index(most)], OCCUPANT_WEIGHT)
    scored = list(zip(bonuses, turns, strict=True))
    return scored, sorted(((t.score + bonus, t.transform, t.name) for bonus, t in scored), key=lambda r: -r[0])


def first_free(ranked: Ranked, attempt: Callable[[np.ndarray], tuple[Any, bool]]) -> tuple[int, float, np.ndarray, str, Any]:
    """A symmetric fixture leaves turns that look alike: of those scoring within SYMMETRY_MARGIN of the best, the
    first whose ``attempt`` (the slot it carries the demonstrated one onto, and whether that slot is free) finds
    the slot free; else the best. Returns (rank, score, transform, name, what ``attempt`` gave)."""
    best = None
    for rank, (score, transform, which) in enumerate(ranked):
        if score < ranked[0][0] - SYMMETRY_MARGIN:
            break
        result, free = attempt(transform)
        if best is None:
            best = (rank, score, transform, which, result)
        if free:
            return rank, score, transform, which, result
    assert best is not None
    return best
