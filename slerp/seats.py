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
a table texture that only comes near the colour does not pass. The seat a placement goes to is then
completed by :func:`with_lost_part`: the part of it in a cast shadow (darker pixels beside it of its
scaled chromaticity: a shadow scales RGB; Lab's a*, b* shrink with the lightness, a*/L and b*/L stay)
and the part read too high for the tray top (a raised plate under depth noise), and by
:func:`with_edge`: its outline's mixed pixels. The pads that register a layout are left as found.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from slerp.registration import View, white_reference
from slerp.tabletop import Tabletop, convex_hull_mask, footprint_area, plane_basis, tray_outline, tray_top_height
from slotnet.imageio import padded_box

CORE_SHARE = 0.15  # the seed's core: eroded by this share of its side (its rim may lie off the seat)
LIGHTNESS_WEIGHT = 0.35  # across views: a seat's lightness moves with the light far more than its hue
LAB_WEIGHTS = np.array([LIGHTNESS_WEIGHT, 1.0, 1.0], np.float32)  # L*, a*, b* in distances across views
ACROSS_TOLERANCE = 30.0  # the first step's Lab distance (lightness weighed down)
WIDE_ACROSS_TOLERANCE = 45.0  # the same where no seat is found at all (a strong light change on another table)
SEAT_AREA_RANGE = (0.4, 2.0)  # a pad's footprint (m²) relative to the slot's; a texture patch or merged pads fall outside
ELONGATION_SLACK = 2.0  # a seat may look this many times more elongated than the slot (a part hidden, a merged corner)
WITHIN_SHARE = 0.6  # a layout's pads lie within this share of its extent of its centre (half, with slack)
CLUSTER_LINK = 3.0  # pads of one layout lie within this many slot sides of a neighbour (two pitches: one pad between may be hidden)
REFERENCE_GREY = 128.0  # the brightness both views are scaled to
SURFACE_MODES = 4  # main colours of a tray top (a print has a few), k-means on a sample of SURFACE_SAMPLE pixels
SURFACE_SAMPLE = 3000
SURFACE_ITERATIONS = 6
MEDIAN_SAMPLE = 20000  # the surface's median over an evenly strided sample of about this many pixels
ANY_COLOUR_MODES = 6  # the surface colours tried as the seat colour where no light model finds it
SPLIT_SHARES = (0.15, 0.25, 0.35)  # seats joined by bridges thinner than these shares of their side are split apart
SURROUND_WIDTH = 0.2  # the ring around a seed, as a share of its side: the gap between neighbouring seats
SURROUND_SHARE = 0.5  # a seed whose colour covers more of its ring than this is no seat (the ring is surface)
RAISED_SEAT_SLACK = 2.0  # a tray top's pixels lie up to this many times the tolerance above its height (raised seats)
EDGE_STEPS = 2  # a seat's outline: up to this many rings of mostly-seat pixels taken back (with_edge)
EDGE_SURFACE_PX = 4  # the surface colour beside a seat: the median of a ring this wide beyond those
SHADE_REACH = 0.5  # a seat's shaded part lies within this share of its side of its lit part
SHADE_MIN_DROP = 8.0  # ... and darker than the lit part by at least this much lightness (L*)
SHADE_CHROMA = 12.0  # ... and within this distance of its scaled chromaticity
SHADE_COLOUR = 20.0  # (or of its colour within this, lightness weighed down: a part left off the tray top by depth noise)
SHADE_RING_SHARE = 0.5  # no completion when more of the surface around the seat than this has the seat's chromaticity
SHADE_MAX_GROWTH = 1.3  # ... or when the completed seat covers more than this times the slot's footprint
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


def scaled_chroma(lab: np.ndarray) -> np.ndarray:
    """float32 (..., 2): a*, b* scaled by mid-grey over the lightness (at least CHROMATICITY_MIN_L): under a shadow
    that scales a surface's RGB, Lab's a*, b* shrink with its lightness; these stay about put."""
    scale = REFERENCE_GREY / np.maximum(lab[..., :1], CHROMATICITY_MIN_L)
    return (lab[..., 1:] - REFERENCE_GREY) * scale


def chromaticity_lab(view: View) -> np.ndarray:
    """A Lab-shaped image of the view's chromaticity alone: lightness set to mid-grey and a*, b* scaled to it (a
    darker light shrinks a* and b* with the lightness). The last model: a saturated seat under a far darker or
    brighter light, where nothing else matches; a grey seat has no chromaticity to match."""
    lab = lab_image(view.matched)
    out = np.full_like(lab, REFERENCE_GREY)
    out[..., 1:] = np.clip(REFERENCE_GREY + scaled_chroma(lab), 0, 255)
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


def slot_shape(table: Tabletop, mask: np.ndarray, on_surface: bool = False) -> SlotShape:
    """The footprint of ``mask``'s valid pixels on the table plane (area 0 under 3 pixels). ``on_surface``: the mask is
    a flat seat, so its pixels' rays are cut with the seat surface's plane (:func:`surface_points`) instead of lifted
    by their depth (a pixel beside a box in front mixes both depths and would stretch the footprint)."""
    x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))  # worked on the mask's box
    inner = mask[y:y + h, x:x + w] & table.valid[y:y + h, x:x + w]
    if inner.sum() < 3:
        return SlotShape(0.0, 1.0)
    rows, cols = np.nonzero(inner)
    rows, cols = rows + y, cols + x
    points = surface_points(table, rows, cols) if on_surface else table.points[rows, cols].astype(np.float64)
    coords = (points @ plane_basis(table.plane.normal).T).astype(np.float32)
    _, sides, _ = cv2.minAreaRect(coords)
    return SlotShape(footprint_area(coords), float(max(sides) / max(min(sides), 1e-6)))


def surface_height(table: Tabletop) -> float:
    """Metres above the table of the surface seats lie on: the tray top, or the table itself without a tray."""
    return tray_top_height(table) if table.tray is not None else 0.0


def surface_points(table: Tabletop, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame points where the rays of the pixels (``rows``, ``cols``) meet the plane of the seat surface
    (:func:`surface_height` above the table); a ray parallel to it keeps its lifted point."""
    k = table.intrinsics
    rays = np.stack([(cols - k.cx) / k.fx, (rows - k.cy) / k.fy, np.ones(len(rows))], axis=1)
    normal = np.asarray(table.plane.normal, np.float64)
    along = rays @ normal
    reach = (surface_height(table) - float(table.plane.offset)) / np.where(np.abs(along) > 1e-9, along, 1.0)
    lifted = table.points[rows, cols].astype(np.float64)
    return np.where((np.abs(along) > 1e-9)[:, None] & (reach > 0)[:, None], rays * reach[:, None], lifted)


def sized_regions(table: Tabletop, close: np.ndarray, shape: SlotShape, min_px: int) -> list[np.ndarray]:
    """The convex hulls of the components of ``close`` (opened, then closed) that ``shape`` admits; a component it
    does not admit is split where thin bridges join seats (:func:`split_component`) and its admitted pieces kept."""
    close = cv2.morphologyEx(close.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    close = cv2.morphologyEx(close, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(close, connectivity=4)
    out = []
    for k in range(1, count):
        if stats[k, cv2.CC_STAT_AREA] < min_px:
            continue
        hull = convex_hull_mask(labels == k)
        found = slot_shape(table, hull, on_surface=True)
        if shape.admits(found):
            out.append(hull)
        elif stats[k, cv2.CC_STAT_AREA] >= 2 * min_px and found.area_m2 >= SEAT_AREA_RANGE[0] * shape.area_m2:
            # (a component too small already only has smaller pieces)
            for share in SPLIT_SHARES:  # the thinnest cut first: a wider one also shrinks the seats
                pieces = [p for p in split_component(table, labels == k, shape, min_px, share)
                          if shape.admits(slot_shape(table, p, on_surface=True))]
                if pieces:
                    out.extend(pieces)
                    break
    return out


def split_component(table: Tabletop, component: np.ndarray, shape: SlotShape, min_px: int, share: float) -> list[np.ndarray]:
    """Convex hulls of ``component``'s pieces once opened by a disc of ``share`` of the slot's side in pixels
    (a stripe of a printed tray near the seat's colour, or a shadow, joins seats by bridges thinner than that),
    each grown back into the component's pixels within the disc's radius. Worked on the component's box."""
    depth = float(np.median(table.depth[component]))
    radius = int(share * np.sqrt(max(shape.area_m2, 0.0)) * table.intrinsics.fx / max(depth, 1e-3))
    if radius < 2:
        return []
    rows, cols = np.nonzero(component)
    y0, x0 = max(0, rows.min() - radius), max(0, cols.min() - radius)
    y1, x1 = rows.max() + radius + 1, cols.max() + radius + 1
    crop = component[y0:y1, x0:x1].astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    opened = cv2.morphologyEx(crop, cv2.MORPH_OPEN, kernel)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=4)
    pieces = []
    for k in range(1, count):
        if stats[k, cv2.CC_STAT_AREA] < min_px:
            continue
        piece = np.zeros(component.shape, bool)
        piece[y0:y1, x0:x1] = (cv2.dilate((labels == k).astype(np.uint8), kernel) > 0) & (crop > 0)
        pieces.append(convex_hull_mask(piece))
    return pieces


def matching_seats(lab: np.ndarray, table: Tabletop, colour: np.ndarray, shape: SlotShape, own_lab: np.ndarray | None = None,
                   colour_tolerance: float = 20.0, height_tolerance_m: float = 0.005, min_px: int = 30,
                   across_tolerance: float = ACROSS_TOLERANCE) -> list[np.ndarray]:
    """The seats of another view's seat ``colour`` (Lab, from :func:`comparable_labs`) and footprint ``shape`` in
    this view (module docstring): near the colour with lightness weighed down, then of this view's own seat colour
    within ``colour_tolerance`` in ``own_lab`` (the view's own Lab image, :func:`lab_image` of its grey-world
    image; default ``lab``; lightness weighed down too: a seat's lit and shaded parts differ mostly in it), and
    the seats of the first step that the second misses."""
    top = tray_top_mask(table, height_tolerance_m)
    if top.sum() < 20:
        return []
    weights = LAB_WEIGHTS
    # nearer the seat colour than any of the surface's: a seat close in colour to its tray stays apart from it
    near = nearer_than_surface(lab, top, colour, across_tolerance, weights)
    found = sized_regions(table, near, shape, min_px)
    if not found:
        return []
    own_lab = lab if own_lab is None else own_lab
    own = np.median(own_lab[np.logical_or.reduce(found) & top], axis=0)
    refined = sized_regions(table, nearer_than_surface(own_lab, top, own, colour_tolerance, weights), shape, min_px)
    # the second step's seats, and those of the first that it missed (its tolerance is tight for a seat in shade)
    return refined + [region for region in found if best_overlap(refined, region) is None]


def with_edge(lab: np.ndarray, top: np.ndarray, seat: np.ndarray, steps: int = EDGE_STEPS) -> np.ndarray:
    """``seat`` with its edge: a colour region loses the pixels its outline crosses (their colour is a mix of the
    seat's and the surface's, and of JPEG's ringing). One ring of pixels at a time, ``steps`` times, the tray-top
    pixels just outside it that are nearer the seat's median colour than the surface's just beyond it (the pixels
    that are mostly seat) are taken in."""
    pad = steps + EDGE_SURFACE_PX + 2
    box = padded_box(seat, pad)
    if box is None:
        return seat
    box_lab, box_top = lab[box], top[box]
    grown = seat[box].copy()
    inner = cv2.erode(grown.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    beyond = (cv2.dilate(grown.astype(np.uint8), np.ones((2 * pad - 1, 2 * pad - 1), np.uint8)) > 0) & box_top
    beyond &= ~(cv2.dilate(grown.astype(np.uint8), np.ones((2 * steps + 3, 2 * steps + 3), np.uint8)) > 0)
    if inner.sum() < 5 or beyond.sum() < 5:
        return seat
    seat_colour, surface_colour = np.median(box_lab[inner], axis=0), np.median(box_lab[beyond], axis=0)
    nearer = np.linalg.norm(box_lab - seat_colour, axis=2) < np.linalg.norm(box_lab - surface_colour, axis=2)
    for _ in range(steps):
        ring = (cv2.dilate(grown.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0) & ~grown & box_top & nearer
        if not ring.any():
            break
        grown |= ring
    out = seat.copy()
    out[box] = grown
    return out


def with_lost_part(lab: np.ndarray, table: Tabletop, top: np.ndarray, seat: np.ndarray, shape: SlotShape) -> np.ndarray:
    """``seat`` with the part of it its colour region lost: the ``top`` pixels next to it (within SHADE_REACH of its
    side) that are darker than it by SHADE_MIN_DROP or more but of its scaled chromaticity (:func:`scaled_chroma`,
    within SHADE_CHROMA: in shade), or of its colour within SHADE_COLOUR (left off by the colour step's tighter tray
    top), joined to it, as one convex hull; ``seat`` itself when the completed seat is larger than SHADE_MAX_GROWTH
    times the slot's footprint (the tray's own surface matched), or the surface around the seat is of its
    chromaticity too (no shade can be told from it)."""
    side = int(np.sqrt(float(seat.sum())))
    reach = int(SHADE_REACH * side)
    if reach < 2 or shape.area_m2 <= 0:
        return seat
    box = padded_box(seat, reach)
    if box is None:
        return seat
    box_lab, box_seat, box_top = lab[box], seat[box], top[box]
    inside = box_seat & box_top
    if inside.sum() < 5:
        return seat
    chroma = scaled_chroma(box_lab)
    seat_chroma = np.median(chroma[inside], axis=0)
    seat_colour = np.median(box_lab[inside], axis=0)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * reach + 1, 2 * reach + 1))
    near = (cv2.dilate(box_seat.astype(np.uint8), kernel) > 0) & box_top & ~box_seat
    same_chroma = np.linalg.norm(chroma - seat_chroma, axis=2) < SHADE_CHROMA
    same_colour = np.linalg.norm((box_lab - seat_colour) * LAB_WEIGHTS, axis=2) < SHADE_COLOUR
    shaded = near & ((same_chroma & (box_lab[..., 0] < seat_colour[0] - SHADE_MIN_DROP)) | same_colour)
    # the surface just around the seat (lit or not) must differ from it in chromaticity
    ring = near & ~shaded
    if not ring.any() or float(same_chroma[ring].mean()) > SHADE_RING_SHARE:
        return seat
    shaded = cv2.morphologyEx(shaded.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0
    count, labels = cv2.connectedComponents((shaded | box_seat).astype(np.uint8), connectivity=8)
    joined = np.isin(labels, np.unique(labels[box_seat])) & (labels > 0)
    if not (joined & shaded).any():
        return seat
    grown = np.zeros(seat.shape, bool)
    grown[box] = joined
    grown = convex_hull_mask(grown | seat)
    if slot_shape(table, grown, on_surface=True).area_m2 > SHADE_MAX_GROWTH * shape.area_m2:
        return seat
    return grown


def colour_modes(pixels: np.ndarray, count: int) -> np.ndarray:
    """(K, 3): ``count`` k-means modes of (N, 3) colours over a sample of SURFACE_SAMPLE, seeded farthest-first from
    the median (deterministic); the pixels themselves when there are fewer."""
    if len(pixels) < count:
        return pixels.reshape(-1, 3)
    pixels = pixels[:: max(1, len(pixels) // SURFACE_SAMPLE)]
    centres = [np.median(pixels, axis=0)]
    for _ in range(count - 1):
        gaps = np.min(np.linalg.norm(pixels[:, None] - np.array(centres)[None], axis=2), axis=1)
        centres.append(pixels[int(np.argmax(gaps))])
    centres_array = np.array(centres)
    for _ in range(SURFACE_ITERATIONS):
        nearest = np.argmin(np.linalg.norm(pixels[:, None] - centres_array[None], axis=2), axis=1)
        centres_array = np.array([pixels[nearest == k].mean(axis=0) if (nearest == k).any() else centres_array[k]
                                  for k in range(len(centres_array))])
    return centres_array


def seats_of_any_colour(lab: np.ndarray, table: Tabletop, colour: np.ndarray, shape: SlotShape, min_px: int = 30) -> list[np.ndarray]:
    """The last resort where no light model finds the seat colour (a far brighter table and light): the surface's
    own colours (:func:`colour_modes`, lightness weighed down, in ``lab``: the view's own Lab image), each one's
    regions of the slot's shape; those of the colour with the most of them (the nearest ``colour`` on a tie), when
    at least two."""
    top = tray_top_mask(table, 0.005)
    weights = LAB_WEIGHTS
    if top.sum() < 20:
        return []
    weighted = lab[top].astype(np.float32) * weights
    modes = colour_modes(weighted, ANY_COLOUR_MODES)
    nearest = np.argmin(np.linalg.norm(weighted[:, None] - modes[None], axis=2), axis=1)
    best: tuple[int, float, list[np.ndarray]] = (0, 0.0, [])
    for k, mode in enumerate(modes):
        member = np.zeros(top.shape, bool)
        member[top] = nearest == k
        regions = sized_regions(table, member, shape, min_px)
        rank = (len(regions), -float(np.linalg.norm(mode - colour * weights)))
        if rank > best[:2]:
            best = (*rank, regions)  # type: ignore[assignment]
    return best[2] if best[0] >= 2 else []


def nearer_than_surface(lab: np.ndarray, top: np.ndarray, colour: np.ndarray, tolerance: float,
                        weights: np.ndarray | None = None) -> np.ndarray:
    """bool (H, W): the pixels of ``top`` within ``tolerance`` of ``colour`` and nearer it than any of the surface's
    colours: the main colours of the pixels beyond the tolerance (:func:`colour_modes`; a striped or printed tray has
    several, and their per-channel median can fall on the seat's colour), and the whole surface's median unless it
    lies within half the tolerance (a mix of a print's colours, not a colour of it). Distances with ``weights``."""
    weights = np.ones(3, np.float32) if weights is None else weights.astype(np.float32)
    pixels = lab[top].astype(np.float32) * weights
    seat = (np.asarray(colour, np.float32) * weights)[None]
    to_seat = ((pixels - seat) ** 2).sum(axis=1)
    keep = to_seat < tolerance**2
    # a mode within the tolerance is the tail of the seats' own colour, not a surface colour
    modes = [m for m in colour_modes(pixels[~keep], SURFACE_MODES) if ((m - seat[0]) ** 2).sum() >= tolerance**2]
    sample = pixels[:: max(1, len(pixels) // MEDIAN_SAMPLE)]
    median = np.median(sample, axis=0) if len(sample) else seat[0]  # the surface's colour on a plain top
    if ((median - seat[0]) ** 2).sum() >= (0.5 * tolerance) ** 2:
        modes.append(median)
    candidates, near_seat = pixels[keep], to_seat[keep]
    inside = np.ones(len(candidates), bool)
    for mode in modes:
        inside &= near_seat < ((candidates - mode) ** 2).sum(axis=1)
    keep[keep] = inside
    near = np.zeros(top.shape, bool)
    near[top] = keep
    return near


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
    """The pads of the layout of extent ``extent_m`` (from the other view): the one with the most pads within the
    extent is the anchor; those pads' centre is the layout's, and the pads within WITHIN_SHARE of the extent of that
    centre are kept (a patch of the colour farther off is no part of it). Pads of an occupied layout may be hidden,
    so the layout is not required to be linked."""
    if len(pads) < 2:
        return list(pads)
    centres = pad_centres(table, pads)
    within = np.linalg.norm(centres[:, None] - centres[None], axis=2) <= extent_m
    anchor = int(np.argmax(within.sum(axis=1)))
    middle = centres[within[anchor]].mean(axis=0)
    keep = np.linalg.norm(centres - middle, axis=1) <= WITHIN_SHARE * extent_m
    return [p for k, p in enumerate(pads) if keep[k]]


def tray_top_mask(table: Tabletop, tolerance_m: float, raised: bool = False) -> np.ndarray:
    """bool (H, W): the tray's top surface (within ``tolerance_m`` of its top height, inside its outline; with
    ``raised``, up to RAISED_SEAT_SLACK times that above it: a seat may be a plate a few mm thick, its far side
    read higher still under depth noise); without a tray, the bare table (seats lying on it)."""
    if table.tray is None:
        elsewhere = np.zeros(table.height.shape, bool)  # what stands on the table
        for region in table.regions:
            elsewhere |= region.mask
        above = table.height
    else:
        elsewhere = ~tray_outline(table)
        above = table.height - tray_top_height(table)
    return (above > -tolerance_m) & (above < (RAISED_SEAT_SLACK if raised else 1.0) * tolerance_m) & ~elsewhere


def seed_core(seed: np.ndarray) -> np.ndarray:
    """``seed`` eroded by ``CORE_SHARE`` of its side (the seed itself when that leaves under 5 pixels)."""
    radius = int(CORE_SHARE * np.sqrt(float(seed.sum())))
    if radius < 1:
        return seed
    core = cv2.erode(seed.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))) > 0
    return core if core.sum() >= 5 else seed


def seat_colour(lab: np.ndarray, top: np.ndarray, seed: np.ndarray, colour_tolerance: float = 20.0) -> np.ndarray | None:
    """The median Lab colour of the surface ``top`` under the seed's core; None when it looks like the surface just
    around the seed (over SURROUND_SHARE of the ring's pixels lie within ``colour_tolerance`` of it). Pixel by pixel,
    not against the surface's median: the median of a striped or printed tray can fall on the seat's colour."""
    under = top & seed_core(seed)
    if under.sum() < 5 or top.sum() < 20:
        return None
    colour = np.median(lab[under], axis=0)
    around = top & surround(seed)
    if around.sum() < 5:
        around = top & ~seed
    if not around.any():
        return colour
    near = np.linalg.norm(lab[around] - colour, axis=1) < colour_tolerance
    return None if float(near.mean()) > SURROUND_SHARE else colour


def surround(seed: np.ndarray) -> np.ndarray:
    """bool (H, W): a ring just outside ``seed`` (from 2 pixels off it to SURROUND_WIDTH of its side), where a seat's
    surface shows between it and its neighbours."""
    side = np.sqrt(float(seed.sum()))
    outer = int(max(3, SURROUND_WIDTH * side)) + 2
    grown = cv2.dilate(seed.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * outer + 1, 2 * outer + 1))) > 0
    return grown & ~(cv2.dilate(seed.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0)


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
