"""Grid trays seen from above: rows x cols of round or square cavities (egg carton, muffin tray,
ice tray, pill organizer, bead box, ...). Each cavity is a slot; its mask is the cavity opening.

params: cavity (round | square), rows, cols ([lo, hi]), material, object, object_fill ([lo, hi]:
object size / cavity size), lid (probability of an open lid lying behind the tray, egg cartons), flaps (probability of one
open lid per cell marked with the day, one-row pill organizers).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from datagen.render.common import add_pick, body_contact_shadow, canvas_for, choose_filled, paint_body, rand_float, rand_int
from datagen.render.draw import (
    Color,
    Light,
    as_list,
    bevel_height,
    dome_height,
    ellipse_polygon,
    hsv,
    material_color,
    poly_coverage,
    rounded_rect_polygon,
)
from datagen.render.objects import LONG_KINDS, draw_top
from datagen.render.randomize import SceneRandomizer
from datagen.render.scene import Scene


@dataclass
class _Tray:
    """The tray's layout in model units (one cell pitch = 1) and its transform to px."""

    rows: int
    cols: int
    cavity: str
    material: str
    kind: str
    border: float
    opening: float  # cavity size / pitch
    extent_w: float
    extent_h: float
    lid: bool
    lid_h: float
    hinge: float
    flaps: bool
    scale: float = 0.0
    ox: float = 0.0
    oy: float = 0.0


def _layout(params: dict[str, Any], rng: np.random.Generator) -> _Tray:
    rows = rand_int(rng, params.get("rows"), (2, 3))
    cols = rand_int(rng, params.get("cols"), (3, 5))
    if rng.random() < 0.3 and rows != cols:  # sometimes the tray lies the other way round
        rows, cols = cols, rows
    border = rng.uniform(0.15, 0.4)
    opening = rng.uniform(0.74, 0.88)
    extent_w, extent_h = cols + 2 * border, rows + 2 * border
    # an egg carton usually lies open with its lid flat behind the tray (part of the placement object)
    lid = bool(rng.random() < float(params.get("lid", 0.0)))
    lid_h = extent_h * rng.uniform(0.8, 0.95) if lid else 0.0
    hinge = 0.06 if lid else 0.0
    # a one-row pill organizer: each cell's lid stands open behind it, marked with the day
    flaps = rows == 1 and bool(rng.random() < float(params.get("flaps", 0.0)))
    if flaps:
        lid_h, hinge = rng.uniform(0.6, 0.8), 0.04
    return _Tray(rows, cols, str(params.get("cavity", "round")), str(params.get("material", "plastic")), str(params["object"]),
                 border, opening, extent_w, extent_h, lid, lid_h, hinge, flaps)


def _lid_coverage(scene: Scene, t: _Tray, rng: np.random.Generator,
                  corner: float) -> tuple[np.ndarray | None, dict[str, Any], Color | None]:
    """The lid (or the row of day flaps, with their colour) behind the tray; moves the tray's origin below it."""
    scale, ox, oy = t.scale, t.ox, t.oy
    if t.flaps:
        flap_color = hsv(rng.uniform(0, 1), rng.uniform(0.3, 0.7), rng.uniform(0.75, 0.95))
        flap_polys = [
            rounded_rect_polygon(
                ox + (t.border + c + 0.5) * scale, oy + t.lid_h * scale / 2 + 0.02 * scale, t.opening * scale, t.lid_h * scale,
                0.08 * scale
            )
            for c in range(t.cols)
        ]
        lid_cov = poly_coverage(scene.shape, flap_polys)
        letters = "SMTWTFS" if t.cols == 7 else "".join(str(i + 1) for i in range(t.cols))
        t.oy += (t.lid_h + t.hinge) * scale
        return lid_cov, {"color": as_list(flap_color), "letters": letters}, flap_color
    if not t.lid:
        return None, {}, None
    lid_cov = poly_coverage(
        scene.shape,
        [rounded_rect_polygon(ox + t.extent_w * scale / 2, oy + t.lid_h * scale / 2, t.extent_w * scale * 0.98, t.lid_h * scale, corner)],
    )
    strap = poly_coverage(
        scene.shape,
        [
            rounded_rect_polygon(
                ox + t.extent_w * scale / 2, oy + (t.lid_h + t.hinge / 2) * scale, t.extent_w * scale * 0.9, t.hinge * scale * 1.6, 0.5
            )
        ],
    )
    t.oy += (t.lid_h + t.hinge) * scale
    return np.maximum(lid_cov, strap), {}, None


def _paint_flaps(scene: Scene, t: _Tray, lid_cov: np.ndarray, flap_color: Color, letters: str) -> None:
    scale, ox, oy = t.scale, t.ox, t.oy
    paint_body(scene, lid_cov, "clear_plastic", flap_color, bevel_height(lid_cov, 0.06 * scale, 0.05 * scale), scale * 0.3)
    text = np.zeros(scene.shape, np.uint8)
    font_scale = 0.022 * scale
    for c, letter in enumerate(letters):
        (tw, th), _ = cv2.getTextSize(letter, cv2.FONT_HERSHEY_SIMPLEX, font_scale, max(1, int(0.06 * scale)))
        org = (int(ox + (t.border + c + 0.5) * scale - tw / 2), int(oy - (t.hinge + t.lid_h / 2) * scale + th / 2))
        cv2.putText(text, letter, org, cv2.FONT_HERSHEY_SIMPLEX, font_scale, 255, max(1, int(0.06 * scale)), cv2.LINE_AA)
    ink = np.asarray(flap_color, np.float32) * 0.35
    scene.paint(np.broadcast_to(ink, scene.shape + (3,)), text.astype(np.float32) / 255.0 * 0.9)


def _paint_lid(scene: Scene, t: _Tray, rng: np.random.Generator, lid_cov: np.ndarray, color: Any, corner: float) -> None:
    """The inside of the lid: a shallow moulded tray with a printed label."""
    scale, ox, oy = t.scale, t.ox, t.oy
    inner = poly_coverage(
        scene.shape,
        [
            rounded_rect_polygon(
                ox + t.extent_w * scale / 2, oy - (t.hinge + t.lid_h / 2) * scale, t.extent_w * scale * 0.86, t.lid_h * scale * 0.82,
                corner * 0.8
            )
        ],
    )
    lid_height = bevel_height(lid_cov, 0.1 * scale, 0.1 * scale) - bevel_height(inner, 0.12 * scale, 0.06 * scale) * inner
    paint_body(scene, lid_cov, t.material, tuple(np.minimum(np.asarray(color) * 1.04, 1.0)), lid_height, scale * 0.5, 0.15 * inner)
    label_color = hsv(rng.uniform(0, 1), rng.uniform(0.3, 0.8), rng.uniform(0.4, 0.9))
    label = poly_coverage(
        scene.shape,
        [
            rounded_rect_polygon(
                ox + t.extent_w * scale / 2 + rng.uniform(-0.2, 0.2) * scale,
                oy - (t.hinge + t.lid_h / 2) * scale,
                t.extent_w * scale * rng.uniform(0.3, 0.5),
                t.lid_h * scale * rng.uniform(0.2, 0.35),
                0.05 * scale,
            )
        ],
    )
    scene.paint(np.broadcast_to(np.asarray(label_color, np.float32), scene.shape + (3,)), label * 0.85)


def _paint_cavities(scene: Scene, t: _Tray, rng: np.random.Generator, body: np.ndarray, body_h: float,
                    color: Any) -> tuple[list[tuple[float, float]], list[np.ndarray]]:
    """The tray body with its cavities (bowls or square wells); returns the cell centres and openings."""
    pitch, ox, oy, border = t.scale, t.ox, t.oy, t.border
    cell_px = t.opening * pitch
    cavity_polys, centers = [], []
    for r in range(t.rows):
        for c in range(t.cols):
            cx = ox + (border + c + 0.5) * pitch
            cy = oy + (border + r + 0.5) * pitch
            centers.append((cx, cy))
            if t.cavity == "round":
                cavity_polys.append(ellipse_polygon(cx, cy, cell_px / 2, cell_px / 2))
            else:
                cavity_polys.append(rounded_rect_polygon(cx, cy, cell_px, cell_px, cell_px * rng.uniform(0.08, 0.25)))
    cavities = poly_coverage(scene.shape, cavity_polys)
    depth = 0.35 * cell_px
    if t.cavity == "round":
        # a spherical bowl per cell, analytic: a polygon's distance field would crease radially
        yy, xx = np.mgrid[0:scene.height, 0:scene.width].astype(np.float32)
        u = np.mod(xx - (ox + border * pitch), pitch) - pitch / 2
        v = np.mod(yy - (oy + border * pitch), pitch) - pitch / 2
        rr = (u * u + v * v) / (cell_px / 2) ** 2
        cavity_depth = (depth * np.sqrt(np.clip(1.0 - rr, 0.0, 1.0))).astype(np.float32)  # bowl
    else:
        cavity_depth = bevel_height(cavities, cell_px * 0.22, depth)  # steep walls, flat floor
    height_map = bevel_height(body, 0.12 * t.scale, body_h) - cavity_depth * cavities
    if t.cavity == "round" and t.material == "cardboard":
        # the raised cones between the cups of a moulded egg carton
        posts = [
            ellipse_polygon(ox + (border + c) * pitch, oy + (border + r) * pitch, pitch * 0.16, pitch * 0.16)
            for r in range(1, t.rows)
            for c in range(1, t.cols)
        ]
        if posts:
            post_cov = poly_coverage(scene.shape, posts)
            height_map = height_map + dome_height(post_cov, pitch * 0.16, pitch * 0.12)
    occlusion = 0.35 * (cavity_depth / depth) * cavities
    paint_body(scene, body, t.material, color, height_map, t.scale * 0.5, occlusion)
    return centers, cavity_polys


def _fill_cavities(scene: Scene, t: _Tray, rng: np.random.Generator, light: Light, params: dict[str, Any], view_deg: float,
                   centers: list[tuple[float, float]], cavity_polys: list[np.ndarray]) -> None:
    """One slot per cavity; a seeded subset holds a pick object."""
    kind, cell_px = t.kind, t.opening * t.scale
    filled = choose_filled(rng, len(centers))
    fill_lo_hi = params.get("object_fill", [0.7, 0.85])
    for index, ((cx, cy), poly) in enumerate(zip(centers, cavity_polys, strict=True)):
        region = poly_coverage(scene.shape, [poly]) >= 0.5
        slot = scene.add_slot(
            region, center=[round(cx, 2), round(cy, 2)], size=round(cell_px, 2), shape=t.cavity, row=index // t.cols,
            col=index % t.cols
        )
        if not filled[index]:
            continue
        fill = rand_float(rng, fill_lo_hi, (0.7, 0.85))
        length = width_ = fill * cell_px
        if kind in LONG_KINDS:
            width_ = length * 0.4
        jitter = (1.0 - fill) * cell_px * 0.25
        angle = float(rng.uniform(0, 360))
        # cups and cans stand out of their cavity: seen obliquely, their top rises above the cavity
        rise = {"cup": 0.5, "can": 0.5, "glass": 0.6}.get(kind, 0.0) * length * float(np.tan(np.deg2rad(view_deg)))
        bx, by = cx + rng.uniform(-jitter, jitter), cy + rng.uniform(-jitter, jitter)
        style: dict[str, Any] = {"rise": rise}
        if kind == "cup":
            style["style"] = "takeaway"  # a drink carrier holds takeaway cups
        sprite, obj_h, obj_params = draw_top(kind, rng, light, bx, by - rise, length, width_, angle, **style)
        # an object sitting in a cavity sticks out less: the cavity hides part of its height
        add_pick(scene, slot, kind, sprite, obj_h * 0.4, obj_params)


def build(params: dict[str, Any], rng: np.random.Generator, light: Light, size: int, view_deg: float = 0.0,
          dr: SceneRandomizer | None = None) -> Scene:
    t = _layout(params, rng)
    height, width, t.scale, t.ox, t.oy = canvas_for(t.extent_w, t.extent_h + t.lid_h + t.hinge, size)
    scene = Scene(height, width, light, rng, dr)
    color = material_color(rng, t.material)
    corner = rng.uniform(0.1, 0.35) * t.scale
    lid_cov, flap_params, flap_color = _lid_coverage(scene, t, rng, corner)
    scale, ox, oy = t.scale, t.ox, t.oy
    body = poly_coverage(
        scene.shape,
        [rounded_rect_polygon(ox + t.extent_w * scale / 2, oy + t.extent_h * scale / 2, t.extent_w * scale, t.extent_h * scale, corner)],
    )
    body_h = 0.08 * scale
    body_contact_shadow(scene, body if lid_cov is None else np.maximum(body, lid_cov), body_h * 0.5)
    if flap_color is not None and lid_cov is not None:
        _paint_flaps(scene, t, lid_cov, flap_color, flap_params["letters"])
    elif lid_cov is not None:
        _paint_lid(scene, t, rng, lid_cov, color, corner)
    centers, cavity_polys = _paint_cavities(scene, t, rng, body, body_h, color)
    _fill_cavities(scene, t, rng, light, params, view_deg, centers, cavity_polys)
    placement = {"rows": t.rows, "cols": t.cols, "cavity": t.cavity, "material": t.material, "color": as_list(color), "lid": t.lid,
                 "flaps": flap_params or None, "view_deg": round(float(view_deg), 3), "border": round(t.border, 4),
                 "opening": round(t.opening, 4), "pitch_px": round(t.scale, 3)}
    scene.params.update({"placement": placement})
    return scene
