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
from benchmarks.devset.hardcases import HardConfig, beside_tray_spot, camera_shots, on_tray_spot, shadow_field
from benchmarks.devset.placement import (
    PLACEMENT_KINDS,
    Op,
    Placement,
    Solid,
    build_placement,
    expand_walls,
    fill_in_hole,
    layout_placement,
    make_prism,
    object_outline,
    pick_photo,
    solid_ops,
)
from benchmarks.devset.scene import (
    Camera,
    Renderer,
    affine,
    ellipse,
    polygon_area,
    table_view,
    transform,
    wall_behind,
)

STYLES = ("removal", "video")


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


def generator_config(generator: int, size: int) -> tuple[DevsetConfig, HardConfig | None]:
    """Generator 1: the first dev set (no hard cases). Generator 2: harder and wider (hard cases, more photographs)."""
    if generator == 1:
        return DevsetConfig(size=size), None
    return DevsetConfig(size=size, max_tilt=40.0, video_object_to_slot=(0.65, 0.98), removal_gain_sigma=0.04,
                        removal_wb_sigma=0.02, jpeg=(60, 92), video_other_slot_probability=0.3,
                        video_edge_probability=0.15), HardConfig()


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


@dataclass
class _Shot:
    """The camera and light of one sample (both frames), chosen before anything is drawn."""

    camera: Camera
    tilt: float
    fov: float
    azimuth: float
    fill: float
    ppu: float  # canvas pixels per plane unit
    light_dir: np.ndarray
    shadow_strength: float


@dataclass
class _PickObject:
    """The pick object: its footprint in the target slot and how it is drawn wherever it lies."""

    family: str
    foot: np.ndarray
    ratio: float
    photo: Photo
    matched: bool
    height: float
    shading: dict[str, float]
    seed: int

    def solid(self, shot: _Shot, foot: np.ndarray, z0: float, tag: str | None) -> Solid:
        # the same object wherever it is: same photo crop (same seed), same shading
        return make_prism(foot, z0, self.height, self.photo, np.random.default_rng(self.seed), shot.ppu, shot.light_dir,
                          shot.shadow_strength, tag, self.shading)


def _aim_camera(rng: np.random.Generator, cfg: DevsetConfig, outline: np.ndarray, pick_hole: np.ndarray, z: float,
                view: tuple[float, float, float, float], n: int) -> tuple[Camera, float]:
    """A camera at (tilt, fov, azimuth) whose view the placement object fills by about ``fill``, with
    the target slot inside the frame; (camera, the fill it got)."""
    tilt, fov, azimuth, fill = view
    camera = None
    for _ in range(30):
        distance = 60.0
        offset = rng.uniform(-0.25, 0.25, 2) * (outline.max(axis=0) - outline.min(axis=0)) * (1 - fill)
        for _ in range(4):
            cam = Camera.looking_at(outline.mean(axis=0) + offset, distance, tilt, azimuth, fov, n)
            area = polygon_area(cam.project(outline, z))
            distance *= math.sqrt(area / (fill * n * n))
        cam = Camera.looking_at(outline.mean(axis=0) + offset, distance, tilt, azimuth, fov, n)
        if _inside_frame(cam, pick_hole, z, n * 0.06):
            camera = cam
            break
        fill *= 0.93
    if camera is None:
        camera = Camera.looking_at(pick_hole.mean(axis=0), distance * 1.3, tilt, azimuth, fov, n)
    return camera, fill


def _pick_object(rng: np.random.Generator, cfg: DevsetConfig, style: str, placement: Placement, pick_index: int,
                 library: PhotoLibrary, low_contrast: tuple[float, float] | None = None) -> _PickObject:
    ratio = float(rng.uniform(*(cfg.object_to_slot if style == "removal" else cfg.video_object_to_slot)))
    family, foot = fill_in_hole(placement.holes[pick_index], placement.hole_families[pick_index], ratio, rng)
    # some pick objects are of the placement object's own material (a white egg in a white carton):
    # then little of the object differs from its empty slot by more than a few grey levels
    matched = rng.random() < cfg.matched_material[STYLES.index(style)] or low_contrast is not None
    photo = placement.material if matched else pick_photo(rng, library.all)
    if low_contrast is not None and placement.floor_material is not None:  # close to the floor it covers
        photo = placement.floor_material
    if matched:  # lit like the floor of a well, sides barely darker: the object hardly stands out
        photo = Photo(photo.name, np.clip(photo.image * rng.uniform(*(low_contrast or (0.65, 0.95))), 0, 255).astype(np.uint8),
                      "texture")
    height = float(rng.uniform(0.3, 1.2) * math.sqrt(polygon_area(foot)))
    shading = {"cover": float(rng.uniform(0.15, 0.7)), "side": float(rng.uniform(0.75, 0.95) if matched else rng.uniform(0.45, 0.8)),
               "specular": float(rng.uniform(0.15, 0.45)) if rng.random() < 0.4 else 0.0}
    if low_contrast is not None:  # a matt object of nearly the floor's very colour
        shading.update({"specular": 0.0, "tone": 0.15})
    return _PickObject(family, foot, ratio, photo, bool(matched), height, shading, int(rng.integers(0, 2 ** 31)))


def _other_slots(rng: np.random.Generator, cfg: DevsetConfig, placement: Placement, pick_index: int, pick: _PickObject,
                 shot: _Shot, library: PhotoLibrary, keep_empty: int | None = None) -> tuple[list[Op], list[int], list[str]]:
    """The other slots: empty, a copy of the pick object, or another object; (ops, empty slots, contents)."""
    ops: list[Op] = []
    empty_holes = []
    contents = []
    for i, hole in enumerate(placement.holes):
        if i == pick_index:
            continue
        roll = rng.random()
        if roll < 0.45 or i == keep_empty:
            empty_holes.append(i)
            contents.append("empty")
            continue
        _, foot = fill_in_hole(hole, placement.hole_families[i], float(rng.uniform(*cfg.object_to_slot)), rng)
        if roll < 0.75:  # a copy of the pick object
            solid = make_prism(foot, placement.floor, pick.height, pick.photo, np.random.default_rng(pick.seed), shot.ppu,
                               shot.light_dir, shot.shadow_strength, None, pick.shading)
            contents.append("copy")
        else:
            solid = make_prism(foot, placement.floor, float(rng.uniform(0.3, 1.2) * math.sqrt(polygon_area(foot))),
                               pick_photo(rng, library.all), rng, shot.ppu, shot.light_dir, shot.shadow_strength)
            contents.append("other")
        ops += solid_ops(solid, shot.camera)
    return ops, empty_holes, contents


def _distractors(rng: np.random.Generator, cfg: DevsetConfig, placement: Placement, pick: _PickObject, shot: _Shot,
                 library: PhotoLibrary) -> tuple[list[Op], list[np.ndarray], list[str]]:
    """Distractors on the table, clear of the placement object and each other; (ops, footprints, photo names)."""
    ops: list[Op] = []
    avoid = [placement.outline]
    names = []
    for _ in range(int(rng.integers(cfg.distractors[0], cfg.distractors[1] + 1))):
        area = polygon_area(pick.foot) * rng.uniform(0.4, 2.5)
        fam = str(rng.choice(["box", "cylinder", "blob", "poly"]))
        foot0 = object_outline(fam, area, rng, aspect=float(rng.uniform(0.5, 2.0)))
        radius = float(np.linalg.norm(foot0, axis=1).max())
        spot = _table_spot(rng, shot.camera, radius, avoid, gap=0.5)
        if spot is None:
            continue
        foot = transform(foot0, affine(float(rng.uniform(0, 2 * math.pi)))) + spot
        flat = rng.random() < 0.3  # cards, papers, labels lying flat
        height = float(rng.uniform(0.03, 0.1) if flat else rng.uniform(0.3, 1.3) * math.sqrt(area))
        photo = pick_photo(rng, library.all)
        ops += solid_ops(make_prism(foot, 0.0, height, photo, rng, shot.ppu, shot.light_dir, shot.shadow_strength), shot.camera)
        avoid.append(foot)
        names.append(photo.name)
    return ops, avoid, names


def _start_near_tray(hrng: np.random.Generator, where: str, placement: Placement, pick: _PickObject, pick_index: int,
                     shot: _Shot, avoid: list[np.ndarray], hard: HardConfig) -> list[Op]:
    """A hard case's start place: on the table beside the placement object, or on its top."""
    local = pick.foot - pick.foot.mean(axis=0)
    if where == "beside_tray":
        foot = beside_tray_spot(hrng, shot.camera, placement.outline, local, avoid, hard.beside_tray_gap)
        z0 = 0.0
    else:
        foot = on_tray_spot(hrng, placement.outline, placement.holes[pick_index], local)
        z0 = placement.height
    return [] if foot is None else solid_ops(pick.solid(shot, foot, z0, "pick"), shot.camera)


def _video_start(rng: np.random.Generator, cfg: DevsetConfig, placement: Placement, pick: _PickObject, shot: _Shot,
                 empty_holes: list[int], avoid: list[np.ndarray], n: int, where: str | None = None) -> tuple[list[Op], str]:
    """Where the pick object lies in the start frame of a video-style sample: another empty slot, half
    out of view at the frame edge, on the table, or (no room there) on the placement object's top.
    ``where`` (``other_slot``) makes another empty slot the place whenever the object fits there."""
    camera = shot.camera
    start_ops: list[Op] = []
    start_where = "absent"
    if empty_holes and (where == "other_slot" or rng.random() < cfg.video_other_slot_probability):
        j = empty_holes[int(rng.integers(len(empty_holes)))]
        hole = placement.holes[j]
        foot = pick.foot - pick.foot.mean(axis=0) + hole.mean(axis=0)
        c = hole.astype(np.float32).reshape(-1, 1, 2)
        if all(cv2.pointPolygonTest(c, (float(x), float(y)), True) >= 0 for x, y in foot):
            start_ops = solid_ops(pick.solid(shot, foot, placement.floor, "pick"), camera)
            start_where = f"slot{j}"
    if not start_ops and rng.random() < cfg.video_edge_probability:
        side = int(rng.integers(4))
        along, across = rng.uniform(0.15, 0.85) * n, rng.uniform(-0.02, 0.06) * n
        px = [(along, across), (n - across, along), (along, n - across), (across, along)][side]
        spot = camera.unproject(np.array([px]))[0]
        local = pick.foot - pick.foot.mean(axis=0)
        start_ops = solid_ops(pick.solid(shot, transform(local, affine(float(rng.uniform(0, 6.3)))) + spot, 0.0, "pick"), camera)
        start_where = "frame_edge"
    if not start_ops:
        local = pick.foot - pick.foot.mean(axis=0)
        radius = float(np.linalg.norm(local, axis=1).max())
        spot = _table_spot(rng, camera, radius, avoid, gap=0.8)
        if spot is None:  # no room on the table in view: it lies on the placement object's top
            spot = placement.outline.mean(axis=0)
            start_ops = solid_ops(pick.solid(shot, transform(local, affine(float(rng.uniform(0, 6.3)))) + spot,
                                             placement.height, "pick"), camera)
            start_where = "tray_top"
        else:
            start_ops = solid_ops(pick.solid(shot, transform(local, affine(float(rng.uniform(0, 6.3)))) + spot, 0.0, "pick"), camera)
            start_where = "table"
    return start_ops, start_where


def _backdrop(rng: np.random.Generator, cfg: DevsetConfig, library: PhotoLibrary, shot: _Shot, placement: Placement,
              ops: list[Op], n: int, table_photo: Photo | None = None, texture_probability: float = 0.75
              ) -> tuple[np.ndarray, Photo, tuple[np.ndarray, np.ndarray] | None, str | None]:
    """The table (of ``table_photo`` when given) and (seen from a tilt, when above everything drawn) a
    wall behind it; (table, its photo, wall, its name)."""
    camera = shot.camera
    drawn = pick_photo(rng, library.textures if rng.random() < texture_probability else library.photos)
    table_photo = table_photo or drawn
    table = table_view(camera, table_photo, rng)
    wall = None
    wall_name = None
    if shot.tilt > 12 and rng.random() < cfg.wall_probability:
        tops = [camera.project(placement.outline, placement.height)[:, 1].min()]
        for op in ops:
            if op.canvas is None:
                continue
            h, w = op.canvas.rgba.shape[:2]
            corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
            tops.append(camera.project(transform(corners, op.canvas.to_plane), op.z)[:, 1].min())
        edge = min(tops) - n * 0.04
        if edge > n * 0.1:
            wall_photo = pick_photo(rng, library.photos if rng.random() < 0.6 else library.textures)
            wall = wall_behind(n, float(rng.uniform(n * 0.06, edge)), wall_photo, rng)
            wall_name = wall_photo.name
    return table, table_photo, wall, wall_name


def _shots(rng: np.random.Generator, cfg: DevsetConfig, style: str) -> list[Shot]:
    """The per-frame camera state: small differences in removal style, a shake and relight in video style."""
    if style == "removal":
        return [Shot.sample(rng, cfg.removal_gain_sigma, cfg.removal_wb_sigma, cfg.jpeg) for _ in range(2)]
    return [Shot.sample(rng, cfg.video_gain_sigma, cfg.video_wb_sigma, cfg.jpeg, cfg.video_shake_px, cfg.video_relight),
            Shot.sample(rng, cfg.video_gain_sigma, cfg.video_wb_sigma, cfg.jpeg, 0.0, cfg.video_relight)]


def _slot_mask(camera: Camera, placement: Placement, pick_index: int, n: int, size: int) -> np.ndarray:
    """The target slot's opening at the top of the placement object, as seen by the camera (output size)."""
    slot_px = np.zeros((n, n), np.uint8)
    shift = 4
    opening = camera.project(placement.holes[pick_index], placement.height)
    cv2.fillPoly(slot_px, [np.round(opening * (1 << shift)).astype(np.int32)], 255, cv2.LINE_AA, shift)
    return _downsample_mask(slot_px.astype(np.float32) / 255.0, size)


def _view(rng: np.random.Generator, hrng: np.random.Generator, cfg: DevsetConfig, hard: HardConfig | None, style: str,
          case: str | None, outline0: np.ndarray, hole0: np.ndarray) -> tuple[float, float, float, float, str | None]:
    """(tilt, fov, azimuth, fill, start place near the placement object or None), before the camera is aimed."""
    tilt = float(rng.uniform(0, cfg.max_tilt) if rng.random() < 0.85 else rng.uniform(0, 8))
    if case == "perspective":
        tilt = float(hrng.uniform(*hard.perspective_tilt))
    fov = float(rng.uniform(*cfg.fov))
    azimuth = float(rng.uniform(0, 360))
    fill = float(rng.uniform(*cfg.fill))
    near = case if case in ("beside_tray", "on_tray") else None
    if style == "video" and case is not None and near is None and case != "other_slot" and hrng.random() < hard.beside_tray_probability:
        near = "beside_tray"
    if near == "beside_tray":  # room on the table around the placement object for the object, on either side
        side = math.sqrt(polygon_area(outline0))
        reach = 2.0 * float(np.linalg.norm(hole0 - hole0.mean(axis=0), axis=1).max())
        fill = min(float(hrng.uniform(*hard.beside_tray_fill)), (side / (side + 2.4 * reach)) ** 2)
    return tilt, fov, azimuth, fill, near


def generate_sample(library: PhotoLibrary, style: str, seed: int, cfg: DevsetConfig, hard: HardConfig | None = None,
                    case: str | None = None) -> Sample:
    """One triplet of ``style`` from ``seed`` (same seed, same library, same config -> same bytes).

    ``case``: generator 2's hard-case kind (with ``hard``); its draws come from a second stream.
    """
    if style not in STYLES:
        raise ValueError(f"style {style!r}: use one of {STYLES}")
    if (case is None) != (hard is None):
        raise ValueError("a hard case needs its HardConfig, and the other way round")
    rng = np.random.default_rng(seed)
    hrng = np.random.default_rng([seed, 2])
    n = cfg.size * cfg.supersample
    kind = str(rng.choice(PLACEMENT_KINDS, p=[0.35, 0.3, 0.2, 0.15]))
    if case in ("other_slot", "on_tray") and kind not in ("grid_tray", "round_wells"):  # several slots, room between them
        kind = str(hrng.choice(["grid_tray", "round_wells"]))
    layout = layout_placement(rng, kind)
    outline0, holes0 = layout[0], layout[1]
    pick_index = int(rng.integers(len(holes0)))
    tilt, fov, azimuth, fill, near = _view(rng, hrng, cfg, hard, style, case, outline0, holes0[pick_index])
    # pose the layout at the origin; choose the camera distance for the fill, then aim near the tray
    pose = affine(float(rng.uniform(-0.4, 0.4)))
    outline = transform(outline0, pose)
    camera, fill = _aim_camera(rng, cfg, outline, transform(holes0[pick_index], pose), layout[3], (tilt, fov, azimuth, fill), n)
    ppu = camera.scale_at(outline.mean(axis=0)) * 1.25
    light_dir = np.array([math.cos(a := rng.uniform(0, 2 * math.pi)), math.sin(a)]) * rng.uniform(0.15, 0.7)
    shot = _Shot(camera, tilt, fov, azimuth, fill, ppu, light_dir, float(rng.uniform(0.2, 0.55)))
    placement = build_placement(rng, kind, pose, library, camera, ppu, light_dir, layout)

    low_contrast = hard.low_contrast_gain if case == "low_contrast" else None
    pick = _pick_object(rng, cfg, style, placement, pick_index, library, low_contrast)
    others = [i for i in range(len(placement.holes)) if i != pick_index]
    keep_empty = others[int(hrng.integers(len(others)))] if case == "other_slot" and others else None
    slot_ops, empty_holes, contents = _other_slots(rng, cfg, placement, pick_index, pick, shot, library, keep_empty)
    distractor_ops, avoid, distractor_names = _distractors(rng, cfg, placement, pick, shot, library)
    scene_ops = list(placement.ops) + slot_ops + distractor_ops
    start_ops, start_where = [], "absent"
    if style == "video" and near is not None:
        start_ops = _start_near_tray(hrng, near, placement, pick, pick_index, shot, avoid, hard)
        start_where = near if start_ops else start_where
    if style == "video" and not start_ops:
        start_ops, start_where = _video_start(rng, cfg, placement, pick, shot, empty_holes, avoid, n, case)
    if start_where == "tray_top" and case is not None:  # on the top, but not over the target slot
        start_ops = _start_near_tray(hrng, "on_tray", placement, pick, pick_index, shot, avoid, hard) or start_ops
    end_ops = solid_ops(pick.solid(shot, pick.foot, placement.floor, "pick"), camera)

    # the table, the wall behind it, the light; both frames render the same scene except the pick object
    same_table = pick.photo if low_contrast is not None and style == "video" else None  # it starts on its own colour
    if same_table is None and hard is not None and hrng.random() < hard.tray_like_table_probability:
        same_table = placement.material
    table, table_photo, wall, wall_name = _backdrop(rng, cfg, library, shot, placement, scene_ops + start_ops + end_ops, n, same_table,
                                                    0.75 if hard is None else hard.table_texture_probability)
    light = SceneLight.sample(rng)
    shots = camera_shots(rng, hard) if case == "camera" else _shots(rng, cfg, style)
    start_render, start_cover = _render(camera, table, wall, scene_ops + start_ops, light_dir)
    end_render, pick_cover = _render(camera, table, wall, scene_ops + end_ops, light_dir)
    shadow = None
    if case == "shadow":  # over one frame only: the hand that moves the object is out of view
        shaded, shadow = shadow_field(hrng, n)
        shadow["frame"] = str(hrng.choice(["start", "end"]))
        if shadow["frame"] == "start":
            start_render = start_render * shaded[..., None]
        else:
            end_render = end_render * shaded[..., None]
    start, start_jpeg = develop(start_render, light, shots[0], cfg.size)
    end, end_jpeg = develop(end_render, light, shots[1], cfg.size)

    slot_mask = _slot_mask(camera, placement, pick_index, n, cfg.size)
    object_mask = _downsample_mask(pick_cover, cfg.size)
    meta = {
        "style": style, "seed": int(seed), "placement": kind, "slots": len(placement.holes), "slot_index": pick_index,
        "other_slots": contents, "object_family": pick.family, "object_photo": pick.photo.name, "matched_material": pick.matched,
        "object_to_slot_area": round(pick.ratio, 4), "table_photo": table_photo.name, "wall_photo": wall_name,
        "distractors": distractor_names, "start_location": start_where,
        "camera": {"tilt_deg": round(tilt, 3), "fov_deg": round(fov, 3), "azimuth_deg": round(azimuth, 3), "fill": round(fill, 4)},
        "shots": {"start": shots[0].describe(), "end": shots[1].describe()},
    }
    if case is not None:
        meta.update({"hard_case": case, "shadow": shadow})
    return Sample(start, end, start_jpeg, end_jpeg, slot_mask, object_mask, _downsample_mask(start_cover, cfg.size), meta)
