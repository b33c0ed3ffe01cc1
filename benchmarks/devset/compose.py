"""One dev-set triplet: a table, a placement object with slots, a pick object, distractors, two shots.

Styles:

* ``removal`` - start is end with the pick object gone (the slot empty); the same scene and camera,
  only the per-shot camera state (gain, white balance, noise, JPEG) differs.
* ``video``   - as in a human demonstration: in start the pick object lies elsewhere (on the table,
  or in another slot), in end it is in the slot; the scene light changes a little and the camera
  shakes by a fraction of a pixel between the shots.

Ground truth, in the end frame: ``slot`` = the opening of the slot the object fills (its outline at
the top of the placement object, seen by the camera); ``object`` = the visible pick object.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from benchmarks.devset.assets import Photo, PhotoLibrary
from benchmarks.devset.effects import SceneLight, Shot, develop
from benchmarks.devset.scene import (
    Camera,
    Canvas,
    CanvasFrame,
    Renderer,
    affine,
    band,
    blob,
    color_shift,
    convex_polygon,
    ellipse,
    polygon_area,
    rounded_rect,
    texture_patch,
    transform,
)

STYLES = ("removal", "video")
PLACEMENT_KINDS = ("grid_tray", "round_wells", "holder", "mat")


@dataclass
class DevsetConfig:
    """Generator knobs. Sizes in output pixels; fractions of the frame area; angles in degrees."""

    size: int = 256
    supersample: int = 2
    max_tilt: float = 35.0
    fov: tuple[float, float] = (40.0, 60.0)
    fill: tuple[float, float] = (0.15, 0.8)            # placement object's share of the frame
    object_to_slot: tuple[float, float] = (0.4, 0.8)   # pick object's footprint / slot opening (area), removal style
    video_object_to_slot: tuple[float, float] = (0.5, 0.88)
    distractors: tuple[int, int] = (0, 5)
    wall_probability: float = 0.35
    jpeg: tuple[int, int] = (70, 95)
    removal_gain_sigma: float = 0.02
    removal_wb_sigma: float = 0.01
    video_gain_sigma: float = 0.05
    video_wb_sigma: float = 0.03
    video_shake_px: float = 0.6
    video_relight: float = 0.06
    video_other_slot_probability: float = 0.2
    # pick objects of the placement object's own material (a white egg in a white carton), per style
    matched_material: tuple[float, float] = (0.75, 0.15)
    video_edge_probability: float = 0.35                # in start the object is half out of view (brought in by hand)


@dataclass
class Solid:
    """An extruded prism: outline (plane coords, posed), base height, height, surfaces, shadow."""

    outline: np.ndarray
    z0: float
    height: float
    top: Canvas
    side_color: np.ndarray
    shadow: Canvas | None
    tag: str | None = None


@dataclass
class Walls:
    """Vertical walls along ``outline`` from z0 to z1, seen from outside (or, ``inward``, from inside a well)."""

    outline: np.ndarray
    z0: float
    z1: float
    color: np.ndarray
    inward: bool = False


@dataclass
class Op:
    """One thing to draw at height ``z``: a horizontal slice (canvas), walls, or image-space polygons."""

    z: float
    canvas: Canvas | None = None
    tag: str | None = None
    walls: Walls | None = None
    polygons: list[tuple[np.ndarray, np.ndarray]] | None = None
    depth: float = 0.0


@dataclass
class Sample:
    start: np.ndarray
    end: np.ndarray
    start_jpeg: bytes
    end_jpeg: bytes
    slot_mask: np.ndarray
    object_mask: np.ndarray
    start_object_mask: np.ndarray  # where the pick object is seen in start (empty in the removal style); not written
    meta: dict[str, Any] = field(default_factory=dict)


# ------------------------------------------------------------------------------------------- surfaces


def _pick(rng: np.random.Generator, items: list[Photo]) -> Photo:
    return items[int(rng.integers(len(items)))]


def _surface(frame: CanvasFrame, photo: Photo, rng: np.random.Generator, cover: float, shift: dict[str, Any]) -> np.ndarray:
    """A texture for a canvas: the crop covers ``cover`` of the photo's shorter side (scaled to fit)."""
    side = max(frame.width, frame.height)
    scale = cover * min(photo.image.shape[:2]) / max(side, 1)
    return color_shift(texture_patch(photo, (frame.height, frame.width), rng, scale=scale), rng, **shift)


def _plastic(frame: CanvasFrame, photo: Photo, rng: np.random.Generator) -> np.ndarray:
    """Uniform coloured plastic with a faint photo texture (many trays are moulded plastic)."""
    hsv = np.array([[[rng.uniform(0, 360), rng.choice([rng.uniform(0.05, 0.25), rng.uniform(0.5, 0.95)]),
                      rng.uniform(0.25, 0.95)]]], np.float32)
    base = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0]
    tex = texture_patch(photo, (frame.height, frame.width), rng, scale=rng.uniform(0.5, 2.0)).mean(axis=2, keepdims=True)
    return np.clip(base * (1.0 + rng.uniform(0.05, 0.3) * (tex - tex.mean())), 0, 1).astype(np.float32)


def _shadow(outline: np.ndarray, height: float, light: np.ndarray, ppu: float, strength: float) -> Canvas:
    """Soft cast shadow of a prism on the surface under it: the outline swept along the light."""
    reach = light * height
    polys = [outline + reach * t for t in np.linspace(0.0, 1.0, 6)]
    frame = CanvasFrame(polys, ppu, pad=int(4 + 0.6 * ppu * (1 + np.linalg.norm(reach) * 0.3)))
    cover = np.zeros((frame.height, frame.width), np.float32)
    for poly in polys:
        cover = np.maximum(cover, frame.mask(poly))
    sigma = max(0.8, 0.15 * ppu * (0.5 + height * 0.4))
    cover = cv2.GaussianBlur(cover, (0, 0), sigma) * strength
    return frame.canvas(np.zeros((frame.height, frame.width, 3), np.float32), cover)


def solid_ops(solid: Solid, camera: Camera) -> list[Op]:
    ops = []
    if solid.shadow is not None:
        ops.append(Op(solid.z0 + 1e-4, solid.shadow))
    ops.append(Op(solid.z0 + solid.height, tag=solid.tag, walls=Walls(solid.outline, solid.z0, solid.z0 + solid.height, solid.side_color)))
    ops.append(Op(solid.z0 + solid.height, solid.top, solid.tag))
    return ops


def _ccw(outline: np.ndarray) -> np.ndarray:
    x, y = outline[:, 0], outline[:, 1]
    signed = float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return outline if signed > 0 else outline[::-1]


def expand_walls(op: Op, camera: Camera, levels: list[float], light: np.ndarray) -> list[Op]:
    """Walls -> polygon ops, one per band between consecutive scene levels, drawn just under the band's top.

    Only the faces turned to the camera are drawn (the others are hidden by the solid itself); each
    face is shaded by its angle to the light. Splitting at every level where a horizontal surface
    exists keeps the painter's order right against those surfaces.
    """
    walls = op.walls
    assert walls is not None
    centre = -camera.R.T @ camera.t
    pts = _ccw(walls.outline)
    nxt = np.roll(pts, -1, axis=0)
    edge = nxt - pts
    normal = np.column_stack([edge[:, 1], -edge[:, 0]])  # outward for a counter-clockwise outline
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-9)
    if walls.inward:
        normal = -normal
    mid = (pts + nxt) / 2
    facing = np.einsum("ij,ij->i", centre[None, :2] - mid, normal) > 0
    toward_light = -light / max(float(np.linalg.norm(light)), 1e-9)
    shade = 0.55 + 0.45 * np.clip(normal @ toward_light, 0, 1)
    cuts = [z for z in levels if walls.z0 < z < walls.z1]
    bounds = [walls.z0, *cuts, walls.z1]
    out = []
    for za, zb in zip(bounds[:-1], bounds[1:], strict=True):
        lo_a, lo_b = camera.project(pts[facing], za), camera.project(nxt[facing], za)
        hi_a, hi_b = camera.project(pts[facing], zb), camera.project(nxt[facing], zb)
        quads = np.stack([lo_a, lo_b, hi_b, hi_a], axis=1)
        colors = walls.color[None, :] * shade[facing][:, None]
        mid3 = np.column_stack([mid[facing], np.full(int(facing.sum()), (za + zb) / 2)])
        depth = float(np.linalg.norm(mid3 - centre, axis=1).mean()) if len(mid3) else 0.0
        out.append(Op(zb - 1e-6, tag=op.tag, polygons=list(zip(quads, colors, strict=True)), depth=depth))
    return out


def make_prism(outline: np.ndarray, z0: float, height: float, photo: Photo, rng: np.random.Generator, ppu: float,
               light: np.ndarray, shadow_strength: float, tag: str | None = None, shading: dict[str, float] | None = None) -> Solid:
    """A pick object or distractor: photo-textured top, darker sides, soft shadow, sometimes a highlight."""
    frame = CanvasFrame([outline], ppu)
    alpha = frame.mask(outline)
    if shading is None:
        shading = {"cover": float(rng.uniform(0.15, 0.7)), "side": float(rng.uniform(0.45, 0.8)),
                   "specular": float(rng.uniform(0.15, 0.45)) if rng.random() < 0.4 else 0.0}
    top = _surface(frame, photo, rng, shading["cover"], {"hue_deg": 8.0})
    if shading["specular"] > 0:
        yy, xx = np.mgrid[0:frame.height, 0:frame.width].astype(np.float32)
        cx, cy = rng.uniform(0.25, 0.75) * frame.width, rng.uniform(0.25, 0.75) * frame.height
        r = rng.uniform(0.1, 0.3) * max(frame.width, frame.height)
        spot = shading["specular"] * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * r * r))
        top = np.clip(top + spot[..., None], 0, 1)
    side = (top * alpha[..., None]).sum(axis=(0, 1)) / max(float(alpha.sum()), 1e-6) * shading["side"]
    shadow = _shadow(outline, height, light, ppu, shadow_strength) if shadow_strength > 0 else None
    return Solid(outline, z0, height, frame.canvas(top, alpha), side.astype(np.float32), shadow, tag)


def object_outline(family: str, area: float, rng: np.random.Generator, aspect: float = 1.0) -> np.ndarray:
    """A pick-object footprint of ``family`` with the given area, centred on the origin, unrotated."""
    if family == "box":
        w = math.sqrt(area * aspect)
        h = area / w
        shape = rounded_rect(w, h, rng.uniform(0.05, 0.3) * min(w, h))
    elif family == "cylinder":
        shape = ellipse(math.sqrt(area * aspect / math.pi), math.sqrt(area / aspect / math.pi))
    elif family == "blob":
        shape = blob(1.0, rng)
    else:
        shape = convex_polygon(1.0, rng, int(rng.integers(5, 9)))
    return shape * math.sqrt(area / polygon_area(shape))


# ------------------------------------------------------------------------------------------ placement


@dataclass
class Placement:
    """A placement object: outline, holes (slot openings, plane coords), height, well depth, its solids."""

    kind: str
    outline: np.ndarray
    holes: list[np.ndarray]
    hole_families: list[str]
    height: float
    depth: float
    ops: list[Op]
    material: Photo

    @property
    def floor(self) -> float:
        return self.height - self.depth


def _grid(rows: int, cols: int, cell_w: float, cell_h: float, wall: float) -> list[np.ndarray]:
    centres = []
    for r in range(rows):
        for c in range(cols):
            centres.append(np.array([(c - (cols - 1) / 2) * (cell_w + wall), (r - (rows - 1) / 2) * (cell_h + wall)]))
    return centres


def layout_placement(rng: np.random.Generator, kind: str) -> tuple[np.ndarray, list[np.ndarray], list[str], float, float]:
    """Top-down layout (unposed): outline, hole outlines, their shape families, height, well depth."""
    if kind == "grid_tray":
        rows, cols = int(rng.integers(1, 4)), int(rng.integers(2, 5))
        cw, ch = rng.uniform(4.0, 9.0), rng.uniform(4.0, 9.0)
        wall = rng.uniform(0.5, 1.6)
        radius = rng.uniform(0.05, 0.35) * min(cw, ch)
        holes = [rounded_rect(cw, ch, radius) + c for c in _grid(rows, cols, cw, ch, wall)]
        outline = rounded_rect(cols * cw + (cols + 1) * wall, rows * ch + (rows + 1) * wall, rng.uniform(0.2, 1.5))
        families = ["rect"] * len(holes)
        height = rng.uniform(1.0, 4.0)
        depth = height * rng.uniform(0.5, 0.9)
    elif kind == "round_wells":
        rows, cols = int(rng.integers(1, 4)), int(rng.integers(2, 5))
        rw = rng.uniform(2.0, 4.5)
        wall = rng.uniform(0.6, 2.0)
        holes = [ellipse(rw, rw) + c for c in _grid(rows, cols, 2 * rw, 2 * rw, wall)]
        outline = rounded_rect(cols * 2 * rw + (cols + 1) * wall, rows * 2 * rw + (rows + 1) * wall, rng.uniform(0.5, 3.0))
        families = ["round"] * len(holes)
        height = rng.uniform(1.0, 3.5)
        depth = height * rng.uniform(0.5, 0.9)
    elif kind == "holder":  # a block with 1-3 shape-matched cutouts (foam insert, tool holder)
        count = int(rng.integers(1, 4))
        size = rng.uniform(4.0, 9.0)
        shapes = [blob(size / 2, rng) if rng.random() < 0.5 else convex_polygon(size / 2, rng, int(rng.integers(4, 8)))
                  for _ in range(count)]
        wall = rng.uniform(1.0, 2.5)
        holes, x = [], 0.0
        widths = [float(s[:, 0].max() - s[:, 0].min()) for s in shapes]
        total = sum(widths) + wall * (count - 1)
        for s, w in zip(shapes, widths, strict=True):
            holes.append(s - [s[:, 0].min() - (x - total / 2), 0.0])
            x += w + wall
        pts = np.concatenate(holes)
        span = pts.max(axis=0) - pts.min(axis=0)
        outline = rounded_rect(span[0] + 2 * wall, span[1] + 2 * wall, rng.uniform(0.3, 2.0)) + (pts.max(axis=0) + pts.min(axis=0)) / 2
        families = ["free"] * len(holes)
        height = rng.uniform(1.5, 4.0)
        depth = height * rng.uniform(0.4, 0.8)
    else:  # mat: a thin pad with printed or lightly recessed slot outlines
        rows, cols = int(rng.integers(1, 3)), int(rng.integers(1, 4))
        cw, ch = rng.uniform(4.0, 9.0), rng.uniform(4.0, 9.0)
        wall = rng.uniform(1.0, 3.0)
        round_slots = rng.random() < 0.5
        holes = [(ellipse(cw / 2, ch / 2) if round_slots else rounded_rect(cw, ch, 0.2 * min(cw, ch))) + c
                 for c in _grid(rows, cols, cw, ch, wall)]
        outline = rounded_rect(cols * cw + (cols + 1) * wall, rows * ch + (rows + 1) * wall, rng.uniform(0.2, 1.0))
        families = ["round" if round_slots else "rect"] * len(holes)
        height = rng.uniform(0.15, 0.5)
        depth = height * rng.uniform(0.1, 0.6)
    return outline, holes, families, float(height), float(depth)


def build_placement(rng: np.random.Generator, kind: str, pose: np.ndarray, library: PhotoLibrary, camera: Camera,
                    ppu: float, light: np.ndarray, layout: tuple[Any, ...]) -> Placement:
    """The placement object's slices: shadow, outer walls, well floors and inner walls, top with holes."""
    outline0, holes0, families, height, depth = layout
    outline = transform(outline0, pose)
    holes = [transform(h, pose) for h in holes0]
    frame = CanvasFrame([outline], ppu, pad=6)
    material = _pick(rng, library.textures)
    if rng.random() < 0.4:
        top_rgb = _plastic(frame, material, rng)
    else:
        top_rgb = _surface(frame, material, rng, float(rng.uniform(0.3, 1.0)), {"hue_deg": 15.0})
    ops: list[Op] = [Op(1e-4, _shadow(outline, height, light, ppu, float(rng.uniform(0.25, 0.5))))]
    side_rgb = top_rgb.reshape(-1, 3).mean(axis=0) * rng.uniform(0.6, 0.85)
    ops.append(Op(height, walls=Walls(outline, 0.0, height, side_rgb.astype(np.float32))))
    floor_z = height - depth
    lined = rng.random() < 0.3
    lining = _surface(frame, _pick(rng, library.textures), rng, 0.5, {}) if lined else top_rgb
    floor_gain = rng.uniform(0.55, 0.9)
    wall_gain = rng.uniform(0.4, 0.7)
    # all wells share the floor height and the wall heights: one canvas each for all of them
    floor_alpha = np.zeros((frame.height, frame.width), np.float32)
    floor_rgb = np.zeros((frame.height, frame.width, 3), np.float32)
    for hole in holes:
        hole_mask = frame.mask(hole)
        # ambient occlusion: the floor darkens towards the walls of the well
        dist = cv2.distanceTransform((hole_mask > 0.5).astype(np.uint8), cv2.DIST_L2, 3) / ppu
        ao = 1.0 - rng.uniform(0.2, 0.5) * np.exp(-dist / max(depth, 0.3))
        inside = hole_mask > 0
        floor_rgb[inside] = (lining * floor_gain * ao[..., None])[inside]
        floor_alpha = np.maximum(floor_alpha, hole_mask)
        ops.append(Op(height, walls=Walls(hole, floor_z, height, (top_rgb.reshape(-1, 3).mean(axis=0) * wall_gain).astype(np.float32),
                                          inward=True)))
    ops.append(Op(floor_z, frame.canvas(floor_rgb, floor_alpha)))
    top_alpha = frame.mask(outline, holes)
    ops.append(Op(height, frame.canvas(top_rgb, top_alpha)))
    if kind == "mat" and rng.random() < 0.6:  # printed slot outlines on the mat
        ink = np.full((frame.height, frame.width, 3), rng.uniform(0.0, 1.0, 3), np.float32)
        ops.append(Op(height + 1e-4, frame.canvas(ink, np.clip(sum(band(frame, h, 1.2, outside=True) for h in holes), 0, 1))))
    material_photo = Photo("placement_material", np.clip(top_rgb * 255.0 + 0.5, 0, 255).astype(np.uint8), "texture")
    return Placement(kind, outline, holes, families, height, depth, ops, material_photo)


# -------------------------------------------------------------------------------------------- scene


def _fill_in_hole(hole: np.ndarray, family: str, ratio: float, rng: np.random.Generator) -> tuple[str, np.ndarray]:
    """A footprint filling ``ratio`` of ``hole``'s area, inside it, at a random offset."""
    area = polygon_area(hole) * ratio
    centre = hole.mean(axis=0)
    local = hole - centre
    if family == "round":
        obj_family = str(rng.choice(["cylinder", "blob", "poly"], p=[0.6, 0.25, 0.15]))
        shape = object_outline(obj_family, area, rng, aspect=float(rng.uniform(0.85, 1.15)))
    elif family == "rect":
        obj_family = str(rng.choice(["box", "cylinder", "poly"], p=[0.6, 0.25, 0.15]))
        span = local.max(axis=0) - local.min(axis=0)
        shape = object_outline(obj_family, area, rng, aspect=float(span[0] / span[1] * rng.uniform(0.85, 1.15)))
    else:  # shape-matched cutout: the object is the cutout, shrunk
        obj_family = "matched"
        shape = local * math.sqrt(ratio)
    # shrink until it fits (an object never pokes through the wall of its well)
    angle = float(rng.uniform(-0.25, 0.25)) if obj_family in ("box", "matched") else float(rng.uniform(0, 2 * math.pi))
    hole_c = local.astype(np.float32).reshape(-1, 1, 2)
    for _ in range(12):
        posed = transform(shape, affine(angle))
        slack = 1.0 - math.sqrt(ratio)
        offset = rng.uniform(-0.5, 0.5, 2) * slack * (local.max(axis=0) - local.min(axis=0)) * 0.5
        cand = posed + offset
        if all(cv2.pointPolygonTest(hole_c, (float(x), float(y)), True) >= 0.15 for x, y in cand[::3]):
            return obj_family, cand + centre
        shape = shape * 0.95
    return obj_family, transform(shape * 0.8, affine(angle)) + centre


def _frame_footprint(camera: Camera, margin: float = 0.0) -> np.ndarray:
    n = camera.size
    px = np.array([[margin, margin], [n - margin, margin], [n - margin, n - margin], [margin, n - margin]], np.float64)
    return camera.unproject(px)


def _inside_frame(camera: Camera, points: np.ndarray, z: float, margin: float) -> bool:
    px = camera.project(points, z)
    n = camera.size
    return bool(np.all(px >= margin) and np.all(px <= n - margin))


def _clear_of(point: np.ndarray, radius: float, polygons: list[np.ndarray], gap: float) -> bool:
    for poly in polygons:
        c = poly.astype(np.float32).reshape(-1, 1, 2)
        if cv2.pointPolygonTest(c, (float(point[0]), float(point[1])), True) > -(radius + gap):
            return False
    return True


def _table_spot(rng: np.random.Generator, camera: Camera, radius: float, avoid: list[np.ndarray], gap: float,
                tries: int = 60) -> np.ndarray | None:
    """A plane point whose disc of ``radius`` is in the frame and clear of ``avoid``."""
    foot = _frame_footprint(camera, margin=camera.size * 0.06)
    lo, hi = foot.min(axis=0), foot.max(axis=0)
    disc = ellipse(radius, radius, 12)
    foot_c = foot.astype(np.float32).reshape(-1, 1, 2)
    for _ in range(tries):
        p = rng.uniform(lo, hi)
        if cv2.pointPolygonTest(foot_c, (float(p[0]), float(p[1])), False) < 0:
            continue
        if not _inside_frame(camera, disc + p, 0.0, camera.size * 0.03):
            continue
        if _clear_of(p, radius, avoid, gap):
            return p
    return None


def _table(camera: Camera, photo: Photo, rng: np.random.Generator) -> np.ndarray:
    """The table top: ``photo`` mapped onto the plane z = 0 and seen through the camera."""
    n = camera.size
    centre = camera.unproject(np.array([[n / 2, n / 2]]))[0]
    px_per_unit = camera.scale_at(centre)
    tex_scale = px_per_unit * rng.uniform(0.5, 1.6)  # photo px per plane unit
    A = affine(float(rng.uniform(0, 2 * math.pi)), tex_scale, rng.uniform(0.3, 0.7) * photo.image.shape[1],
               rng.uniform(0.3, 0.7) * photo.image.shape[0]) @ affine(tx=-centre[0], ty=-centre[1])
    image_to_photo = A @ np.linalg.inv(camera.homography(0.0))
    out = cv2.warpPerspective(photo.image, image_to_photo, (n, n), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_REFLECT_101)
    return color_shift(out.astype(np.float32) / 255.0, rng, hue_deg=10.0, value=(0.6, 1.1))


def _wall(n: int, edge_row: float, photo: Photo, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A photograph behind the table's far edge (rows above ``edge_row``), straight alpha."""
    h, w = photo.image.shape[:2]
    crop = rng.uniform(0.4, 0.9)
    ch, cw = int(h * crop), int(w * crop)
    y, x = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
    wall = cv2.resize(photo.image[y:y + ch, x:x + cw], (n, n), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    wall = color_shift(wall, rng, hue_deg=5.0, value=(0.5, 0.9))
    rows = np.arange(n, dtype=np.float32)[:, None] + 0.5
    alpha = np.clip(edge_row - rows, 0, 1) * np.ones((1, n), np.float32)
    wall[np.abs(rows[:, 0] - edge_row) < max(1.0, n / 200)] *= 0.35  # the table's dark edge
    return wall, alpha


def _render(camera: Camera, table: np.ndarray, wall: tuple[np.ndarray, np.ndarray] | None, ops: list[Op],
            light: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    levels = sorted({round(op.z, 6) for op in ops if op.canvas is not None} | {round(op.walls.z0, 6) for op in ops if op.walls})
    drawn: list[Op] = []
    for op in ops:
        drawn += expand_walls(op, camera, levels, light) if op.walls is not None else [op]
    renderer = Renderer(camera, tags=("pick",))
    renderer.fill(table)
    if wall is not None:
        renderer.draw_image_space(*wall)
    # by height; at one height the farther first
    for _, op in sorted(enumerate(drawn), key=lambda item: (item[1].z, -item[1].depth, item[0])):
        if op.polygons is not None:
            renderer.draw_polygons(op.polygons, op.tag)
        else:
            assert op.canvas is not None
            renderer.draw(op.canvas, op.z, op.tag)
    return renderer.image, renderer.coverage["pick"]


def _downsample_mask(mask: np.ndarray, size: int) -> np.ndarray:
    return cv2.resize(mask.astype(np.float32), (size, size), interpolation=cv2.INTER_AREA) > 0.5


def generate_sample(library: PhotoLibrary, style: str, seed: int, cfg: DevsetConfig) -> Sample:
    """One triplet of ``style`` from ``seed`` (same seed, same library, same config -> same bytes)."""
    if style not in STYLES:
        raise ValueError(f"style {style!r}: use one of {STYLES}")
    rng = np.random.default_rng(seed)
    n = cfg.size * cfg.supersample
    kind = str(rng.choice(PLACEMENT_KINDS, p=[0.35, 0.3, 0.2, 0.15]))
    layout = layout_placement(rng, kind)
    outline0, holes0 = layout[0], layout[1]
    pick_index = int(rng.integers(len(holes0)))
    tilt = float(rng.uniform(0, cfg.max_tilt) if rng.random() < 0.85 else rng.uniform(0, 8))
    fov = float(rng.uniform(*cfg.fov))
    azimuth = float(rng.uniform(0, 360))
    fill = float(rng.uniform(*cfg.fill))
    # pose the layout at the origin; choose the camera distance for the fill, then aim near the tray
    pose = affine(float(rng.uniform(-0.4, 0.4)))
    outline = transform(outline0, pose)
    pick_hole = transform(holes0[pick_index], pose)
    camera = None
    for _ in range(30):
        distance = 60.0
        offset = rng.uniform(-0.25, 0.25, 2) * (outline.max(axis=0) - outline.min(axis=0)) * (1 - fill)
        for _ in range(4):
            cam = Camera.looking_at(outline.mean(axis=0) + offset, distance, tilt, azimuth, fov, n)
            area = polygon_area(cam.project(outline, layout[3]))
            distance *= math.sqrt(area / (fill * n * n))
        cam = Camera.looking_at(outline.mean(axis=0) + offset, distance, tilt, azimuth, fov, n)
        if _inside_frame(cam, pick_hole, layout[3], n * 0.06):
            camera = cam
            break
        fill *= 0.93
    if camera is None:
        camera = Camera.looking_at(pick_hole.mean(axis=0), distance * 1.3, tilt, azimuth, fov, n)
    ppu = camera.scale_at(outline.mean(axis=0)) * 1.25
    light_dir = np.array([math.cos(a := rng.uniform(0, 2 * math.pi)), math.sin(a)]) * rng.uniform(0.15, 0.7)
    shadow_strength = float(rng.uniform(0.2, 0.55))
    placement = build_placement(rng, kind, pose, library, camera, ppu, light_dir, layout)

    # the pick object and the other slots' contents
    ratio = float(rng.uniform(*(cfg.object_to_slot if style == "removal" else cfg.video_object_to_slot)))
    obj_family, pick_foot = _fill_in_hole(placement.holes[pick_index], placement.hole_families[pick_index], ratio, rng)
    # some pick objects are of the placement object's own material (a white egg in a white carton):
    # then little of the object differs from its empty slot by more than a few grey levels
    matched = rng.random() < cfg.matched_material[STYLES.index(style)]
    obj_photo = placement.material if matched else _pick(rng, library.all)
    if matched:  # lit like the floor of a well, sides barely darker: the object hardly stands out
        obj_photo = Photo(obj_photo.name, np.clip(obj_photo.image * rng.uniform(0.65, 0.95), 0, 255).astype(np.uint8), "texture")
    obj_height = float(rng.uniform(0.3, 1.2) * math.sqrt(polygon_area(pick_foot)))
    obj_shading = {"cover": float(rng.uniform(0.15, 0.7)), "side": float(rng.uniform(0.75, 0.95) if matched else rng.uniform(0.45, 0.8)),
                   "specular": float(rng.uniform(0.15, 0.45)) if rng.random() < 0.4 else 0.0}
    obj_seed = int(rng.integers(0, 2 ** 31))

    def pick_solid(foot: np.ndarray, z0: float, tag: str | None) -> Solid:
        # the same object wherever it is: same photo crop (same seed), same shading
        return make_prism(foot, z0, obj_height, obj_photo, np.random.default_rng(obj_seed), ppu, light_dir,
                          shadow_strength, tag, obj_shading)

    scene_ops: list[Op] = list(placement.ops)
    empty_holes = []
    contents = []
    for i, hole in enumerate(placement.holes):
        if i == pick_index:
            continue
        roll = rng.random()
        if roll < 0.45:
            empty_holes.append(i)
            contents.append("empty")
            continue
        fam, foot = _fill_in_hole(hole, placement.hole_families[i], float(rng.uniform(*cfg.object_to_slot)), rng)
        if roll < 0.75:  # a copy of the pick object
            solid = make_prism(foot, placement.floor, obj_height, obj_photo, np.random.default_rng(obj_seed), ppu, light_dir,
                               shadow_strength, None, obj_shading)
            contents.append("copy")
        else:
            solid = make_prism(foot, placement.floor, float(rng.uniform(0.3, 1.2) * math.sqrt(polygon_area(foot))),
                               _pick(rng, library.all), rng, ppu, light_dir, shadow_strength)
            contents.append("other")
        scene_ops += solid_ops(solid, camera)

    # distractors on the table
    avoid = [placement.outline]
    distractor_names = []
    for _ in range(int(rng.integers(cfg.distractors[0], cfg.distractors[1] + 1))):
        area = polygon_area(pick_foot) * rng.uniform(0.4, 2.5)
        fam = str(rng.choice(["box", "cylinder", "blob", "poly"]))
        foot0 = object_outline(fam, area, rng, aspect=float(rng.uniform(0.5, 2.0)))
        radius = float(np.linalg.norm(foot0, axis=1).max())
        spot = _table_spot(rng, camera, radius, avoid, gap=0.5)
        if spot is None:
            continue
        foot = transform(foot0, affine(float(rng.uniform(0, 2 * math.pi)))) + spot
        flat = rng.random() < 0.3  # cards, papers, labels lying flat
        height = float(rng.uniform(0.03, 0.1) if flat else rng.uniform(0.3, 1.3) * math.sqrt(area))
        photo = _pick(rng, library.all)
        scene_ops += solid_ops(make_prism(foot, 0.0, height, photo, rng, ppu, light_dir, shadow_strength), camera)
        avoid.append(foot)
        distractor_names.append(photo.name)

    # where the pick object is in the start frame (video style)
    start_where = "absent"
    start_ops: list[Op] = []
    if style == "video":
        if empty_holes and rng.random() < cfg.video_other_slot_probability:
            j = empty_holes[int(rng.integers(len(empty_holes)))]
            hole = placement.holes[j]
            foot = pick_foot - pick_foot.mean(axis=0) + hole.mean(axis=0)
            c = hole.astype(np.float32).reshape(-1, 1, 2)
            if all(cv2.pointPolygonTest(c, (float(x), float(y)), True) >= 0 for x, y in foot):
                start_ops = solid_ops(pick_solid(foot, placement.floor, "pick"), camera)
                start_where = f"slot{j}"
        if not start_ops and rng.random() < cfg.video_edge_probability:
            side = int(rng.integers(4))
            along, across = rng.uniform(0.15, 0.85) * n, rng.uniform(-0.02, 0.06) * n
            px = [(along, across), (n - across, along), (along, n - across), (across, along)][side]
            spot = camera.unproject(np.array([px]))[0]
            local = pick_foot - pick_foot.mean(axis=0)
            start_ops = solid_ops(pick_solid(transform(local, affine(float(rng.uniform(0, 6.3)))) + spot, 0.0, "pick"), camera)
            start_where = "frame_edge"
        if not start_ops:
            local = pick_foot - pick_foot.mean(axis=0)
            radius = float(np.linalg.norm(local, axis=1).max())
            spot = _table_spot(rng, camera, radius, avoid, gap=0.8)
            if spot is None:  # no room on the table in view: it lies on the placement object's top
                spot = placement.outline.mean(axis=0)
                start_ops = solid_ops(pick_solid(transform(local, affine(float(rng.uniform(0, 6.3)))) + spot,
                                                 placement.height, "pick"), camera)
                start_where = "tray_top"
            else:
                start_ops = solid_ops(pick_solid(transform(local, affine(float(rng.uniform(0, 6.3)))) + spot, 0.0, "pick"), camera)
                start_where = "table"
    end_ops = solid_ops(pick_solid(pick_foot, placement.floor, "pick"), camera)

    # the table, the wall behind it, the light; both frames render the same scene except the pick object
    table_photo = _pick(rng, library.textures if rng.random() < 0.75 else library.photos)
    table = _table(camera, table_photo, rng)
    wall = None
    wall_name = None
    if tilt > 12 and rng.random() < cfg.wall_probability:
        tops = [camera.project(placement.outline, placement.height)[:, 1].min()]
        for op in scene_ops + start_ops + end_ops:
            if op.canvas is None:
                continue
            h, w = op.canvas.rgba.shape[:2]
            corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
            tops.append(camera.project(transform(corners, op.canvas.to_plane), op.z)[:, 1].min())
        edge = min(tops) - n * 0.04
        if edge > n * 0.1:
            wall_photo = _pick(rng, library.photos if rng.random() < 0.6 else library.textures)
            wall = _wall(n, float(rng.uniform(n * 0.06, edge)), wall_photo, rng)
            wall_name = wall_photo.name
    light = SceneLight.sample(rng)
    if style == "removal":
        shots = [Shot.sample(rng, cfg.removal_gain_sigma, cfg.removal_wb_sigma, cfg.jpeg) for _ in range(2)]
    else:
        shots = [Shot.sample(rng, cfg.video_gain_sigma, cfg.video_wb_sigma, cfg.jpeg, cfg.video_shake_px, cfg.video_relight),
                 Shot.sample(rng, cfg.video_gain_sigma, cfg.video_wb_sigma, cfg.jpeg, 0.0, cfg.video_relight)]
    start_render, start_cover = _render(camera, table, wall, scene_ops + start_ops, light_dir)
    end_render, pick_cover = _render(camera, table, wall, scene_ops + end_ops, light_dir)
    start, start_jpeg = develop(start_render, light, shots[0], cfg.size)
    end, end_jpeg = develop(end_render, light, shots[1], cfg.size)

    slot_px = np.zeros((n, n), np.uint8)
    shift = 4
    opening = camera.project(placement.holes[pick_index], placement.height)
    cv2.fillPoly(slot_px, [np.round(opening * (1 << shift)).astype(np.int32)], 255, cv2.LINE_AA, shift)
    slot_mask = _downsample_mask(slot_px.astype(np.float32) / 255.0, cfg.size)
    object_mask = _downsample_mask(pick_cover, cfg.size)
    meta = {
        "style": style, "seed": int(seed), "placement": kind, "slots": len(placement.holes), "slot_index": pick_index,
        "other_slots": contents, "object_family": obj_family, "object_photo": obj_photo.name, "matched_material": bool(matched),
        "object_to_slot_area": round(ratio, 4), "table_photo": table_photo.name, "wall_photo": wall_name,
        "distractors": distractor_names, "start_location": start_where,
        "camera": {"tilt_deg": round(tilt, 3), "fov_deg": round(fov, 3), "azimuth_deg": round(azimuth, 3), "fill": round(fill, 4)},
        "shots": {"start": shots[0].describe(), "end": shots[1].describe()},
    }
    return Sample(start, end, start_jpeg, end_jpeg, slot_mask, object_mask, _downsample_mask(start_cover, cfg.size), meta)
