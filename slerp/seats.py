"""Flat seats: marked regions on the tray top (a coaster, a printed square) found by colour.

A seat has no cavity; it differs from the tray top by colour. Seeded by a region known to lie on
the seat (the placed object's footprint, or a slot carried from the other view), the seat colour is
the median CIE Lab colour of the tray-top pixels under the seed's core (after a grey-world white
balance); every tray-top region of that colour is a seat, as its convex hull. Each view's Lab image
is converted once (:func:`lab_image`) and handed to these functions.

Across two views the light's brightness and colour change, so a seat's Lab colour moves (its lightness
by up to half the scale). :func:`comparable_labs` gives the two views' Lab images under three models of
the change (white balance and brightness normalised on what stands on the table; grey world over each
whole image; chromaticity alone), tried in turn, and :func:`matching_seats` finds the other view's
seats in two steps: pads near the colour with lightness weighed down and of the slot's size on the
table plane, then the pads of that view's own seat colour (the median over the first ones), so that
a table texture that only comes near the colour does not pass.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from slerp.registration import View, white_reference
from slerp.tabletop import Tabletop, convex_hull_mask, footprint_area, tray_outline, tray_top_height

CORE_SHARE = 0.15  # the seed's core: eroded by this share of its side (its rim may lie off the seat)
LIGHTNESS_WEIGHT = 0.35  # across views: a seat's lightness moves with the light far more than its hue
ACROSS_TOLERANCE = 30.0  # the first step's Lab distance (lightness weighed down)
SEAT_AREA_RANGE = (0.4, 2.0)  # a pad's footprint (m²) relative to the slot's; a texture patch or merged pads fall outside
ELONGATION_SLACK = 2.0  # a seat may look this many times more elongated than the slot (a part hidden, a merged corner)
CLUSTER_LINK = 2.0  # pads of one layout lie within this many slot sides of a neighbour (pitch = side + wall)
REFERENCE_GREY = 128.0  # the brightness both views are scaled to
CHROMATICITY_MIN_L = 48.0  # darker pixels' a*, b* are mostly noise: they are not scaled up further


def lab_image(balanced: np.ndarray) -> np.ndarray:
    """float32 (H, W, 3): CIE Lab of a white-balanced RGB uint8 image (OpenCV's 8-bit scaling)."""
    return cv2.cvtColor(balanced, cv2.COLOR_RGB2LAB).astype(np.float32)


def brightness_normalised(view: View) -> np.ndarray:
    """float32 Lab of the view's ``matched`` image (white-balanced on what stands on the table) scaled so that the
    same reference averages REFERENCE_GREY: the same things in both views, lit differently."""
    reference = white_reference(view.tabletop)
    pixels = view.matched.reshape(-1, 3) if reference is None else view.matched[reference]
    gain = REFERENCE_GREY / max(float(pixels.astype(np.float32).mean()), 1.0)
    return lab_image(np.clip(view.matched.astype(np.float32) * gain, 0, 255).astype(np.uint8))


def comparable_labs(human: View, robot: View, whole: tuple[np.ndarray, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The two views' Lab images for comparing a seat's colour across them, under three models of the light change,
    the likelier first: brightness-normalised on the standing things (the tray is most of that reference) and grey
    world over each whole image (``whole``: each view's :func:`lab_image` of its grey-world image; the table, the
    same in most scenes, is most of it), the second first without a tray in both views; last their chromaticity
    alone (:func:`chromaticity_lab`)."""
    normalised = (brightness_normalised(human), brightness_normalised(robot))
    pairs = [normalised, whole] if human.tabletop.has_tray and robot.tabletop.has_tray else [whole, normalised]
    return [*pairs, (chromaticity_lab(human), chromaticity_lab(robot))]


def chromaticity_lab(view: View) -> np.ndarray:
    """A Lab-shaped image of the view's chromaticity alone: lightness set to mid-grey and a*, b* scaled to it (a
    darker light shrinks a* and b* with the lightness). The last model: a saturated seat under a far darker or
    brighter light, where nothing else matches; a grey seat has no chromaticity to match."""
    lab = lab_image(view.matched)
    scale = REFERENCE_GREY / np.maximum(lab[..., :1], CHROMATICITY_MIN_L)
    out = np.full_like(lab, REFERENCE_GREY)
    out[..., 1:] = np.clip(REFERENCE_GREY + (lab[..., 1:] - REFERENCE_GREY) * scale, 0, 255)
    return out


@dataclass
class SlotShape:
    """A slot's footprint on the table plane: its area (m²) and the ratio of its long to its short side."""

    area_m2: float
    elongation: float

    def admits(self, other: SlotShape) -> bool:
        """True when ``other`` could be a seat of this shape: SEAT_AREA_RANGE of the area, and no more elongated
        than ELONGATION_SLACK allows (a stripe of the table's texture of about the right area is long and thin)."""
        if self.area_m2 <= 0:
            return True
        low, high = SEAT_AREA_RANGE
        return low * self.area_m2 <= other.area_m2 <= high * self.area_m2 and other.elongation <= ELONGATION_SLACK * self.elongation


def slot_shape(table: Tabletop, mask: np.ndarray) -> SlotShape:
    """The footprint of ``mask``'s valid pixels on the table plane (area 0 under 3 pixels)."""
    inner = mask & table.valid
    if inner.sum() < 3:
        return SlotShape(0.0, 1.0)
    coords = table.plane_coordinates(inner).astype(np.float32)
    _, sides, _ = cv2.minAreaRect(coords)
    return SlotShape(footprint_area(coords), float(max(sides) / max(min(sides), 1e-6)))


def sized_regions(table: Tabletop, close: np.ndarray, shape: SlotShape, min_px: int) -> list[np.ndarray]:
    """The convex hulls of the components of ``close`` (opened, then closed) that ``shape`` admits."""
    close = cv2.morphologyEx(close.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    close = cv2.morphologyEx(close, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(close, connectivity=4)
    out = []
    for k in range(1, count):
        if stats[k, cv2.CC_STAT_AREA] < min_px:
            continue
        hull = convex_hull_mask(labels == k)
        if shape.admits(slot_shape(table, hull)):
            out.append(hull)
    return out


def matching_seats(lab: np.ndarray, table: Tabletop, colour: np.ndarray, shape: SlotShape, own_lab: np.ndarray | None = None,
                   colour_tolerance: float = 20.0, height_tolerance_m: float = 0.005, min_px: int = 30) -> list[np.ndarray]:
    """The seats of another view's seat ``colour`` (Lab, from :func:`comparable_labs`) and footprint ``shape`` in
    this view (module docstring): near the colour with lightness weighed down, then of this view's own seat colour
    within ``colour_tolerance`` in ``own_lab`` (the view's own Lab image, :func:`lab_image` of its grey-world
    image; default ``lab``), and the seats of the first step that the second misses."""
    top = tray_top_mask(table, height_tolerance_m)
    if top.sum() < 20:
        return []
    surface = np.median(lab[top], axis=0)  # the seats are a small share of it
    weights = np.array([LIGHTNESS_WEIGHT, 1.0, 1.0], np.float32)
    to_seat = np.linalg.norm((lab - colour) * weights, axis=2)
    # nearer the seat colour than the surface's: a seat close in colour to its tray stays apart from it
    near = top & (to_seat < ACROSS_TOLERANCE) & (to_seat < np.linalg.norm((lab - surface) * weights, axis=2))
    found = sized_regions(table, near, shape, min_px)
    if not found:
        return []
    own_lab = lab if own_lab is None else own_lab
    own, surface = np.median(own_lab[np.logical_or.reduce(found) & top], axis=0), np.median(own_lab[top], axis=0)
    to_own = np.linalg.norm(own_lab - own, axis=2)
    refined = sized_regions(table, top & (to_own < colour_tolerance) & (to_own < np.linalg.norm(own_lab - surface, axis=2)), shape, min_px)
    # the second step's seats, and those of the first that it missed (its tolerance is tight for a seat in shade)
    return refined + [region for region in found if best_overlap(refined, region) is None]


def pad_centres(table: Tabletop, pads: list[np.ndarray]) -> np.ndarray:
    """(N, 2) metres: each pad's centre on the table plane (inf for a pad without depth)."""
    return np.array([table.plane_coordinates(p & table.valid).mean(axis=0) if (p & table.valid).any() else [np.inf, np.inf]
                     for p in pads]).reshape(-1, 2)


def pad_cluster(table: Tabletop, pads: list[np.ndarray], shape: SlotShape, seed: int | None) -> list[np.ndarray]:
    """The pads of the layout holding pad ``seed``: those linked to it through pads whose centres on the table plane
    lie within CLUSTER_LINK slot sides of each other (a stray patch of the seat's colour elsewhere is no part of it)."""
    if len(pads) < 2 or seed is None:
        return list(pads)
    centres = pad_centres(table, pads)
    near = np.linalg.norm(centres[:, None] - centres[None], axis=2) <= CLUSTER_LINK * np.sqrt(max(shape.area_m2, 1e-6))
    group, frontier = {seed}, [seed]
    while frontier:
        linked = {j for j in np.flatnonzero(near[frontier.pop()]) if j not in group}
        group |= linked
        frontier.extend(linked)
    return [p for k, p in enumerate(pads) if k in group]


def layout_extent(table: Tabletop, pads: list[np.ndarray], shape: SlotShape) -> float:
    """Metres: the largest distance between two pad centres of a layout plus a slot side."""
    centres = pad_centres(table, pads)
    finite = centres[np.isfinite(centres).all(axis=1)]
    spread = float(np.linalg.norm(finite[:, None] - finite[None], axis=2).max()) if len(finite) else 0.0
    return spread + np.sqrt(max(shape.area_m2, 0.0))


def pads_within(table: Tabletop, pads: list[np.ndarray], extent_m: float) -> list[np.ndarray]:
    """The most pads that lie within ``extent_m`` (a layout's extent from the other view) of one of them; pads of an
    occupied layout may be hidden, so the layout is not required to be linked."""
    if len(pads) < 2:
        return list(pads)
    centres = pad_centres(table, pads)
    within = np.linalg.norm(centres[:, None] - centres[None], axis=2) <= extent_m
    anchor = int(np.argmax(within.sum(axis=1)))
    return [p for k, p in enumerate(pads) if within[anchor, k]]


def tray_top_mask(table: Tabletop, tolerance_m: float) -> np.ndarray:
    """bool (H, W): the tray's top surface (within ``tolerance_m`` of its top height, inside its outline); without
    a tray, the bare table (seats lying on it)."""
    if table.tray is None:
        standing = np.zeros(table.height.shape, bool)
        for region in table.regions:
            standing |= region.mask
        return (np.abs(table.height) < tolerance_m) & ~standing
    return tray_outline(table) & (np.abs(table.height - tray_top_height(table)) < tolerance_m)


def seed_core(seed: np.ndarray) -> np.ndarray:
    """``seed`` eroded by ``CORE_SHARE`` of its side (the seed itself when that leaves under 5 pixels)."""
    radius = int(CORE_SHARE * np.sqrt(float(seed.sum())))
    if radius < 1:
        return seed
    core = cv2.erode(seed.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))) > 0
    return core if core.sum() >= 5 else seed


def seat_colour(lab: np.ndarray, top: np.ndarray, seed: np.ndarray, colour_tolerance: float = 20.0) -> np.ndarray | None:
    """The median Lab colour of the surface ``top`` under the seed's core; None when it looks like the rest of the surface."""
    under = top & seed_core(seed)
    if under.sum() < 5 or top.sum() < 20:
        return None
    colour = np.median(lab[under], axis=0)
    surface = np.median(lab[top & ~seed], axis=0) if (top & ~seed).any() else colour
    return None if np.linalg.norm(colour - surface) < colour_tolerance else colour


def seat_regions(lab: np.ndarray, table: Tabletop, seed: np.ndarray | None, colour_tolerance: float = 20.0,
                 height_tolerance_m: float = 0.005, min_px: int = 30, colour: np.ndarray | None = None) -> list[np.ndarray]:
    """Every surface region of the seed's colour (or of ``colour``, Lab), as convex hulls (empty when the
    seed looks like the bare surface); ``lab`` is the view's :func:`lab_image`."""
    top = tray_top_mask(table, height_tolerance_m)
    if colour is None:
        colour = None if seed is None else seat_colour(lab, top, seed, colour_tolerance)
    if colour is None:
        return []
    close = top & (np.linalg.norm(lab - colour, axis=2) < colour_tolerance)
    close = cv2.morphologyEx(close.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    close = cv2.morphologyEx(close, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))  # an object standing on a seat splits it
    count, labels, stats, _ = cv2.connectedComponentsWithStats(close, connectivity=4)
    return [convex_hull_mask(labels == k) for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= min_px]


def best_overlap(regions: list[np.ndarray], seed: np.ndarray) -> int | None:
    """Index of the region sharing the most pixels with ``seed`` (None when none does)."""
    overlaps = [int((r & seed).sum()) for r in regions]
    return int(np.argmax(overlaps)) if overlaps and max(overlaps) > 0 else None
