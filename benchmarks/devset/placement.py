"""The dev set's placement objects and solids: extruded prisms with photo surfaces and shadows, the
slot layouts of each placement kind, and filling a slot with an object footprint."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from benchmarks.devset.assets import Photo, PhotoLibrary
from benchmarks.devset.scene import (
    Camera,
    Canvas,
    CanvasFrame,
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

PLACEMENT_KINDS = ("grid_tray", "round_wells", "holder", "mat")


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


# ------------------------------------------------------------------------------------------- surfaces


def pick_photo(rng: np.random.Generator, items: list[Photo]) -> Photo:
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
    tone = shading.get("tone")  # the spread of the colour shift (1: the usual one)
    shift = {"hue_deg": 8.0} if tone is None else {"hue_deg": 8.0 * tone, "sat": (1 - 0.3 * tone, 1 + 0.25 * tone),
                                                   "value": (1 - 0.25 * tone, 1 + 0.15 * tone),
                                                   "contrast": (1 - 0.2 * tone, 1 + 0.15 * tone)}
    top = _surface(frame, photo, rng, shading["cover"], shift)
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
    floor_material: Photo | None = None  # what the floor of a well looks like (lining, lit as a floor)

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
    material = pick_photo(rng, library.textures)
    if rng.random() < 0.4:
        top_rgb = _plastic(frame, material, rng)
    else:
        top_rgb = _surface(frame, material, rng, float(rng.uniform(0.3, 1.0)), {"hue_deg": 15.0})
    ops: list[Op] = [Op(1e-4, _shadow(outline, height, light, ppu, float(rng.uniform(0.25, 0.5))))]
    side_rgb = top_rgb.reshape(-1, 3).mean(axis=0) * rng.uniform(0.6, 0.85)
    ops.append(Op(height, walls=Walls(outline, 0.0, height, side_rgb.astype(np.float32))))
    floor_z = height - depth
    lined = rng.random() < 0.3
    lining = _surface(frame, pick_photo(rng, library.textures), rng, 0.5, {}) if lined else top_rgb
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
    floor_photo = Photo("placement_floor", np.clip(lining * floor_gain * 255.0 + 0.5, 0, 255).astype(np.uint8), "texture")
    return Placement(kind, outline, holes, families, height, depth, ops, material_photo, floor_photo)


# -------------------------------------------------------------------------------------------- scene


def fill_in_hole(hole: np.ndarray, family: str, ratio: float, rng: np.random.Generator) -> tuple[str, np.ndarray]:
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
