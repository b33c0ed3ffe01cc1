"""Rigid transforms between two RGB-D views of one rigid thing, from its lifted masks.

A thing standing on the table (a box, the tray) gets a frame in each view: the origin on the
centre of its top face (the minimum-area rectangle of the top-face points projected onto the
table plane), z along the table normal, x along the rectangle's long side. The transform between
the views is ``F_b · Rz(k·90°) · F_a⁻¹`` for each turn k the rectangle allows (two for an oblong,
four for a square); every hypothesis, and any other one (a keypoint fit), is scored by carrying the
source pixels into the target view: how many land in the target mask, agree with its depth and
look alike there (normalised cross-correlation of grey values, which ignores gain and offset).

A fixture (the tray, a set of seats: a thing whose top height is given) whose slot layout is
symmetric looks the same turned by its symmetry angle, so its turns are scored jointly on every cue
that breaks the symmetry (:func:`fixture_turns`): the fit above, the fine detail of its top face
(per-channel NCC of band-passed colour over the top face only, which ignores each channel's gain:
print, grain, a label) and, where the table is the same in both views, the static scene: SIFT on the
table around the fixture gives the camera motion, and a moved fixture is taken to turn less than a
flip (a cost growing with its turn relative to the table). :func:`turn_confidence` says how far the
best turn stands above its symmetric alternatives.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from slerp.geometry import apply_transform, make_transform, project_points, rotation_z
from slerp.static_table import DISTINCT_TURN_DEG, table_motion, turn_about_normal
from slerp.tabletop import Tabletop, plane_basis

TOP_FACE_M = 0.006  # points within this of a thing's top height belong to its top face
SQUARE_RATIO = 0.85  # a rectangle whose sides differ less than this ratio may be turned by 90 degrees
APPEARANCE_WEIGHT = 1.0  # the fixture top face's band-passed colour NCC, in [-1, 1]
TURN_PRIOR_WEIGHT = 0.6  # a fixture's cost of a half turn relative to the table (linear in the turn)
VIEW_PRIOR_WEIGHT = 0.1  # without the table: a tie-break, the cost of a half turn relative to the viewer
# the viewer tie-break holds only for cameras looking from about one place: tilts (off the table normal) within
# this, and the target camera not this much nearer the table along its axis (a camera is only ever moved back)
SAME_PLACE_TILT_DEG = 12.0
SAME_PLACE_NEARER = 0.85
AMBIGUOUS_MARGIN = 0.15  # turns whose joint scores differ less than this cannot be told apart
BAND_SIGMAS_PX = (1.5, 6.0)  # the top face's detail: print, grain, a label
SHIFT_PX = 2  # the detail is compared at the best of the target shifts within this (a fit is a few px off)
WHITE_REFERENCE_MIN_PX = 2000


@dataclass
class View:
    """One RGB-D view analysed: its image (RGB uint8) and its tabletop."""

    image: np.ndarray
    gray: np.ndarray  # float32 (H, W)
    balanced: np.ndarray  # RGB uint8, grey-world white balance (colours compared within the view)
    tabletop: Tabletop
    chroma: np.ndarray  # float32 (H, W, 2): CIE a*, b* of ``matched`` (colour apart from brightness)
    matched: np.ndarray  # RGB uint8, white-balanced on what stands on the table (:func:`white_reference`): across views
    name: str = ""  # which frame, the key of ``motions``
    motions: dict[str, Any] = field(default_factory=dict)  # static scene motion to another view, by its name


def gray_world(image: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """RGB uint8 with each channel scaled so that the pixels under ``reference`` (default: all) average to grey."""
    pixels = image.reshape(-1, 3) if reference is None else image[reference]
    means = pixels.astype(np.float32).mean(axis=0) + 1e-3
    return np.clip(image.astype(np.float32) * (means.mean() / means), 0, 255).astype(np.uint8)


def white_reference(tabletop: Tabletop) -> np.ndarray | None:
    """What stands on the table (the tray, the objects, the distractors: the same things in both views) as the
    white-balance reference; None (the whole image) when that is too little. Grey world over the whole image
    takes the table's colour for the light's: with another table it shifts every colour, and the object's hue
    no longer matches across the views."""
    standing = tabletop.outline.copy()
    for region in tabletop.regions:
        standing |= region.mask
    standing &= tabletop.valid
    return standing if standing.sum() >= WHITE_REFERENCE_MIN_PX else None


def masked_band_pass(image: np.ndarray, mask: np.ndarray, sigmas: tuple[float, float] = BAND_SIGMAS_PX) -> np.ndarray:
    """RGB float32 of the pixels under ``mask``: a fine minus a coarse blur (``sigmas``), each taken over the mask alone
    (normalised convolution), so print and grain stay while shading, highlights and the neighbouring
    surfaces (a cavity's shaded walls) do not leak in. Zero off the mask."""
    weight = mask.astype(np.float32)
    rgb = image.astype(np.float32) * weight[..., None]
    bands = []
    for sigma in sigmas:
        norm = cv2.GaussianBlur(weight, (0, 0), sigma)[..., None]
        bands.append(cv2.GaussianBlur(rgb, (0, 0), sigma) / np.maximum(norm, 1e-3))
    return (bands[0] - bands[1]) * weight[..., None]


def make_view(image: np.ndarray, tabletop: Tabletop, name: str = "") -> View:
    matched = gray_world(image, white_reference(tabletop))
    chroma = cv2.cvtColor(matched, cv2.COLOR_RGB2LAB)[..., 1:].astype(np.float32)
    return View(image, cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32), gray_world(image), tabletop, chroma,
                matched, name=name)


def ncc(a: np.ndarray, b: np.ndarray) -> float:
    """Normalised cross-correlation of two equally long value arrays (0 when either is flat)."""
    a, b = a - a.mean(), b - b.mean()
    denominator = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum()) / denominator if denominator > 1e-6 else 0.0


@dataclass
class ThingFrame:
    frame: np.ndarray  # (4, 4) thing -> camera
    sides_m: tuple[float, float]  # long, short side of the top face
    top_m: float  # height of the top face above the table


def thing_frame(tabletop: Tabletop, mask: np.ndarray, top_m: float | None = None) -> ThingFrame | None:
    """The frame of the thing under ``mask`` (see the module docstring); None when too few points."""
    heights = tabletop.height[mask & tabletop.valid]
    if heights.size < 12:
        return None
    top = float(np.percentile(heights, 95)) if top_m is None else top_m
    face = mask & tabletop.valid & (np.abs(tabletop.height - top) < TOP_FACE_M + 0.01 * top)
    if face.sum() < 12:
        face = mask & tabletop.valid
    basis = plane_basis(tabletop.plane.normal)
    coords = tabletop.points[face].astype(np.float64) @ basis.T
    (cx, cy), (w, h), angle = cv2.minAreaRect(coords.astype(np.float32))
    theta = np.deg2rad(angle)
    if h > w:
        theta += np.pi / 2
        w, h = h, w
    normal = tabletop.plane.normal
    x_axis = np.cos(theta) * basis[0] + np.sin(theta) * basis[1]
    y_axis = np.cross(normal, x_axis)
    origin = cx * basis[0] + cy * basis[1] + (top - tabletop.plane.offset) * normal
    return ThingFrame(make_transform(np.stack([x_axis, y_axis, normal], axis=1), origin), (float(w), float(h)), top)


def frame_hypotheses(source: ThingFrame, target: ThingFrame) -> list[np.ndarray]:
    """``F_t · Rz(k·90°) · F_s⁻¹`` for the turns the source rectangle allows."""
    long_side, short_side = source.sides_m
    square = long_side > 0 and short_side / long_side > SQUARE_RATIO
    turns = (0, 1, 2, 3) if square else (0, 2)
    inverse = np.linalg.inv(source.frame)
    return [target.frame @ make_transform(rotation_z(k * np.pi / 2), np.zeros(3)) @ inverse for k in turns]


def sample_pixels(mask: np.ndarray, valid: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows, cols of at most ``count`` evenly strided pixels of ``mask & valid``."""
    rows, cols = np.nonzero(mask & valid)
    if len(rows) > count:
        keep = np.linspace(0, len(rows) - 1, count).astype(np.int64)
        rows, cols = rows[keep], cols[keep]
    return rows, cols


def transform_score(transform: np.ndarray, source: View, source_mask: np.ndarray, target: View, target_mask: np.ndarray,
                    samples: int = 1500, depth_tolerance_m: float = 0.012, parts: dict[str, float] | None = None) -> float:
    """In [-1, 3]: share of carried source pixels inside the target mask + share agreeing with the
    target depth (or hidden behind it) + the mean NCC of their grey values and of their chroma (a*, b*);
    ``parts`` (when given) receives the four terms."""
    rows, cols = sample_pixels(source_mask, source.tabletop.valid, samples)
    if len(rows) < 10:
        return -1.0
    moved = apply_transform(transform, source.tabletop.points[rows, cols].astype(np.float64))
    pixels, in_front = project_points(moved, target.tabletop.intrinsics)
    u = np.rint(pixels[:, 0]).astype(np.int64)
    v = np.rint(pixels[:, 1]).astype(np.int64)
    h, w = target_mask.shape
    inside_image = in_front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if inside_image.sum() < 10:
        return -1.0
    u, v, moved = u[inside_image], v[inside_image], moved[inside_image]
    n = len(rows)
    in_mask = float(target_mask[v, u].sum()) / n
    seen_depth = target.tabletop.depth[v, u]
    agree = float((moved[:, 2] > seen_depth - depth_tolerance_m).sum()) / n  # on the surface or hidden behind it
    rows, cols = rows[inside_image], cols[inside_image]
    grey = ncc(source.gray[rows, cols], target.gray[v, u])
    colour = ncc(source.chroma[rows, cols].ravel(), target.chroma[v, u].ravel())  # tells apart colours of equal brightness
    if parts is not None:
        parts.update(in_mask=in_mask, depth=agree, grey=grey, colour=colour)
    return in_mask + agree + 0.5 * (grey + colour)


def rank_hypotheses(hypotheses: list[np.ndarray], names: list[str], source: View, source_mask: np.ndarray, target: View,
                    target_mask: np.ndarray) -> list[tuple[float, np.ndarray, str]]:
    """(score, transform, name) of every hypothesis, best first."""
    ranked = [(transform_score(t, source, source_mask, target, target_mask), t, n) for t, n in zip(hypotheses, names, strict=True)]
    return sorted(ranked, key=lambda r: -r[0])


@dataclass
class TurnScore:
    """One hypothesis of a fixture's registration: its joint score (``cues``: the part from the fixture and the
    table, which says how sure the turn is; ``score`` adds the viewer tie-break), the transform and the parts."""

    score: float
    transform: np.ndarray
    name: str
    parts: dict[str, float]
    cues: float = 0.0


def viewer_turn(transform: np.ndarray, source: View, target: View) -> float:
    """Degrees: how much ``transform`` turns a thing relative to each camera's image-up direction on the table
    (0 when the thing keeps its pose as each viewer sees it)."""
    angles = []
    for view, axis in ((source, plane_basis(source.tabletop.plane.normal)[0]), (target, None)):
        normal = view.tabletop.plane.normal
        up = np.array([0.0, -1.0, 0.0]) - (normal[1] * -1.0) * normal  # image up, dropped onto the table
        up /= max(float(np.linalg.norm(up)), 1e-9)
        if axis is None:
            axis = transform[:3, :3] @ plane_basis(source.tabletop.plane.normal)[0]
            axis -= (axis @ normal) * normal
        angles.append(np.degrees(np.arctan2(np.cross(up, axis) @ normal, up @ axis)))
    return float((angles[1] - angles[0] + 180.0) % 360.0 - 180.0)


def camera_pose_on_table(tabletop: Tabletop) -> tuple[float, float]:
    """(tilt in degrees off the table normal, distance in metres along the optical axis to the table) of the camera."""
    normal = tabletop.plane.normal
    along = max(-float(normal[2]), 1e-6)  # the optical axis (0, 0, 1) against the normal, which points at the camera
    return float(np.degrees(np.arccos(np.clip(along, -1.0, 1.0)))), float(tabletop.plane.offset) / along


def same_standpoint(source: View, target: View) -> bool:
    """Whether both cameras plausibly look from one place (a person's, where the tray was set down facing them): the
    same tilt within SAME_PLACE_TILT_DEG and the target not nearer than SAME_PLACE_NEARER of the source's distance.
    A camera at another tilt or much nearer stands elsewhere, and its image-up says nothing about the tray's turn
    (a robot camera 40-180 degrees of azimuth away makes the viewer tie-break pick the mirror turn more often than not)."""
    (tilt_s, distance_s), (tilt_t, distance_t) = camera_pose_on_table(source.tabletop), camera_pose_on_table(target.tabletop)
    return abs(tilt_s - tilt_t) <= SAME_PLACE_TILT_DEG and distance_t >= SAME_PLACE_NEARER * distance_s


def carry_pixels(transform: np.ndarray, source: View, rows: np.ndarray, cols: np.ndarray,
                 target: View) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Source pixels moved by ``transform`` into the target image: (keep, v, u, moved z) for those landing inside."""
    moved = apply_transform(transform, source.tabletop.points[rows, cols].astype(np.float64))
    pixels, in_front = project_points(moved, target.tabletop.intrinsics)
    u = np.rint(pixels[:, 0]).astype(np.int64)
    v = np.rint(pixels[:, 1]).astype(np.int64)
    h, w = target.gray.shape
    keep = in_front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    return keep, v[keep], u[keep], moved[keep, 2]


def top_face(view: View, mask: np.ndarray, top_m: float, sigmas: tuple[float, float] = BAND_SIGMAS_PX) -> tuple[np.ndarray, np.ndarray]:
    """The top face under ``mask`` (pixels within TOP_FACE_M of ``top_m``, eroded by 2 px) and its
    masked band-pass colour (:func:`masked_band_pass`, computed in the face's bounding box)."""
    face = mask & view.tabletop.valid & (np.abs(view.tabletop.height - top_m) < TOP_FACE_M)
    face = cv2.erode(face.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0  # off the rims' edges: walls seen from one side
    detail = np.zeros((*face.shape, 3), np.float32)
    rows, cols = np.nonzero(face)
    if len(rows):
        y0, y1, x0, x1 = max(rows.min() - 8, 0), rows.max() + 9, max(cols.min() - 8, 0), cols.max() + 9
        detail[y0:y1, x0:x1] = masked_band_pass(view.image[y0:y1, x0:x1], face[y0:y1, x0:x1], sigmas)
    return face, detail


def top_face_agreement(transform: np.ndarray, source: View, faces: tuple[tuple[np.ndarray, np.ndarray], ...], target: View,
                       samples: int = 2500, depth_tolerance_m: float = 0.008, shift_px: int = SHIFT_PX) -> float:
    """Mean per-channel NCC of the band-passed colour (:func:`top_face`: ``faces`` of source and target) of the
    source's top face and of the target's top face pixels it lands on, at the best whole-pixel shift of the
    target within ``shift_px`` (each channel's gain and offset cancel; 0 where under 30 pixel pairs)."""
    (face_s, detail_s), (face_t, detail_t) = faces
    rows, cols = sample_pixels(face_s, source.tabletop.valid, samples)
    if len(rows) < 30:
        return 0.0
    keep, v, u, z = carry_pixels(transform, source, rows, cols, target)
    on_face = face_t[v, u] & (np.abs(z - target.tabletop.depth[v, u]) < depth_tolerance_m)
    if on_face.sum() < 30:
        return 0.0
    a = detail_s[rows[keep][on_face], cols[keep][on_face]]
    v, u = v[on_face], u[on_face]
    h, w = face_t.shape
    best = -1.0
    for dv in range(-shift_px, shift_px + 1):
        for du in range(-shift_px, shift_px + 1):
            b = detail_t[np.clip(v + dv, 0, h - 1), np.clip(u + du, 0, w - 1)]
            best = max(best, float(np.mean([ncc(a[:, c], b[:, c]) for c in range(3)])))
    return best


def static_motion(source: View, target: View, seed: int = 0) -> np.ndarray | None:
    """The camera motion between the views from the bare table alone (``p_target = S · p_source`` for points that
    stay put; :func:`slerp.static_table.table_motion`), or None. Cached by name."""
    if target.name and target.name in source.motions:
        return source.motions[target.name]
    found = table_motion((source.image, source.tabletop), (target.image, target.tabletop), seed)
    if target.name:
        source.motions[target.name] = found
    return found


def rotation_gap_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (degrees) of the rotation between two transforms."""
    cosine = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


def frames_and_hypotheses(source: View, source_mask: np.ndarray, target: View, target_mask: np.ndarray,
                          extra: list[np.ndarray] | None, tops_m: tuple[float, float] | None) -> tuple[list[np.ndarray], list[str]]:
    frame_s = thing_frame(source.tabletop, source_mask, None if tops_m is None else tops_m[0])
    frame_t = thing_frame(target.tabletop, target_mask, None if tops_m is None else tops_m[1])
    hypotheses: list[np.ndarray] = []
    names: list[str] = []
    if frame_s is not None and frame_t is not None:
        for k, transform in enumerate(frame_hypotheses(frame_s, frame_t)):
            hypotheses.append(transform)
            names.append(f"frames turn {k}")
    for transform in extra or []:
        hypotheses.append(transform)
        names.append("keypoints")
    return hypotheses, names


def fixture_turns(source: View, source_mask: np.ndarray, target: View, target_mask: np.ndarray, tops_m: tuple[float, float],
                  extra: list[np.ndarray] | None = None) -> list[TurnScore]:
    """Every hypothesis of a fixture's registration scored on all its cues (module docstring), best first:
    ``in_mask`` + ``depth`` (:func:`transform_score`'s geometric terms) + APPEARANCE_WEIGHT x ``top_face``
    - TURN_PRIOR_WEIGHT x |``turn_deg``| / 180 (the turn relative to the table), or where the table was not
    matched and both cameras look from one place (:func:`same_standpoint`) - VIEW_PRIOR_WEIGHT x
    |``viewer_turn_deg``| / 180 (relative to the viewers), a tie-break kept out of ``cues``. The parts are kept
    (``grey`` and ``colour`` for the record only)."""
    hypotheses, names = frames_and_hypotheses(source, source_mask, target, target_mask, extra, tops_m)
    if not hypotheses:
        return []
    static = static_motion(source, target)
    faces = (top_face(source, source_mask, tops_m[0]), top_face(target, target_mask, tops_m[1]))
    same_place = static is None and same_standpoint(source, target)
    out = []
    for transform, name in zip(hypotheses, names, strict=True):
        terms: dict[str, float] = {}
        carried = transform_score(transform, source, source_mask, target, target_mask, parts=terms)
        if not terms:  # nothing of the fixture lands in the target's view: the geometric score's -1, no parts
            terms = {"in_mask": carried, "depth": 0.0}
        parts = {"top_face": top_face_agreement(transform, source, faces, target), **terms}
        # no grey / chroma NCC over the whole fixture: its walls look alike from alike viewpoints, which would
        # favour the turn that keeps the tray's pose relative to the camera, not a cue of the tray itself
        score = parts["in_mask"] + parts["depth"] + APPEARANCE_WEIGHT * parts["top_face"]
        cues = score
        if static is not None:
            parts["turn_deg"] = turn_about_normal(np.linalg.inv(static) @ transform, source.tabletop.plane.normal)
            cues = score = score - TURN_PRIOR_WEIGHT * abs(parts["turn_deg"]) / 180.0
        else:  # people set a tray down facing them, and cameras look from where people stand: a weak tie-break
            parts["viewer_turn_deg"] = viewer_turn(transform, source, target)
            if same_place:
                score -= VIEW_PRIOR_WEIGHT * abs(parts["viewer_turn_deg"]) / 180.0
        out.append(TurnScore(float(score), transform, name, {k: round(float(v), 4) for k, v in parts.items()}, float(cues)))
    return sorted(out, key=lambda t: -t.score)


def turn_confidence(ranked: list[tuple[float, np.ndarray]], chosen: int = 0) -> tuple[float | None, list[int]]:
    """How far hypothesis ``chosen`` scores above the best hypothesis of another turn (None without one; negative
    when another turn scored higher), and the indices of the other turns within AMBIGUOUS_MARGIN of it."""
    score, transform = ranked[chosen]
    others = [(k, s) for k, (s, t) in enumerate(ranked) if k != chosen and rotation_gap_deg(t, transform) > DISTINCT_TURN_DEG]
    if not others:
        return None, []
    margin = score - max(s for _, s in others)
    return float(margin), [k for k, s in others if abs(score - s) < AMBIGUOUS_MARGIN]


def register_thing(source: View, source_mask: np.ndarray, target: View, target_mask: np.ndarray,
                   extra: list[np.ndarray] | None = None, tops_m: tuple[float, float] | None = None,
                   ranked: bool = False) -> Any:
    """The transform carrying the thing under ``source_mask`` onto the one under ``target_mask``:
    the best of the frame hypotheses and ``extra`` (e.g. a keypoint fit). ``tops_m``: the top-face
    heights in both views when known, which makes the thing a fixture (the tray, seats: boxes standing
    in it are higher) scored by :func:`fixture_turns`. Returns (T, score, which), (None, -inf, "none")
    without hypotheses, or with ``ranked`` every (score, T, which) best first."""
    if tops_m is not None:
        order = [(t.score, t.transform, t.name) for t in fixture_turns(source, source_mask, target, target_mask, tops_m, extra)]
    else:
        hypotheses, names = frames_and_hypotheses(source, source_mask, target, target_mask, extra, None)
        order = rank_hypotheses(hypotheses, names, source, source_mask, target, target_mask)
    if ranked:
        return order
    if not order:
        return None, -np.inf, "none"
    score, transform, name = order[0]
    return transform, score, name
