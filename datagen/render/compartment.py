"""Compartment organizers seen from above: a tray divided by walls into compartments (utensil,
tool, pen, food organizers, battery compartments, toy vehicles). Each compartment is a slot.

params: layout (columns | grid | bento), cells ([lo, hi]), material, object, object_fill,
decor (wheels: a toy vehicle's wheels and cab).
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from datagen.render.common import add_pick, body_contact_shadow, canvas_for, choose_filled, paint_body, rand_float, rand_int
from datagen.render.draw import Light, as_list, bevel_height, material_color, poly_coverage, rounded_rect_polygon
from datagen.render.objects import LONG_KINDS, draw_top
from datagen.render.randomize import SceneRandomizer
from datagen.render.scene import Scene

Rect = tuple[float, float, float, float]  # x, y, w, h in model units


def _layout(rng: np.random.Generator, layout: str, cells: int) -> tuple[float, float, list[Rect]]:
    """Tray extent (w, h) and compartment rectangles in model units."""
    if layout == "columns":
        length = rng.uniform(1.6, 2.4)
        weights = rng.uniform(0.75, 1.3, cells)
        widths = weights / weights.sum() * cells * rng.uniform(0.45, 0.6)
        xs = np.concatenate([[0.0], np.cumsum(widths)])
        return float(xs[-1]), length, [(float(xs[i]), 0.0, float(widths[i]), length) for i in range(cells)]
    if layout == "grid":
        rows = 1 if cells <= 3 else 2
        cols = int(np.ceil(cells / rows))
        cw, ch = rng.uniform(0.9, 1.3), rng.uniform(0.9, 1.3)
        return (
            cols * cw,
            rows * ch,
            [(c * cw, r * ch, cw, ch) for r in range(rows) for c in range(cols)][:cells]
            if cells == rows * cols
            else _grid_merge(rng, rows, cols, cw, ch, cells),
        )
    # bento: guillotine splits of the largest cell
    w, h = rng.uniform(1.6, 2.2), rng.uniform(1.1, 1.5)
    rects: list[Rect] = [(0.0, 0.0, w, h)]
    while len(rects) < cells:
        rects.sort(key=lambda r: -r[2] * r[3])
        x, y, rw, rh = rects.pop(0)
        t = rng.uniform(0.38, 0.62)
        if rw >= rh:
            rects += [(x, y, rw * t, rh), (x + rw * t, y, rw * (1 - t), rh)]
        else:
            rects += [(x, y, rw, rh * t), (x, y + rh * t, rw, rh * (1 - t))]
    rects.sort(key=lambda r: (round(r[1], 3), r[0]))
    return w, h, rects


def _grid_merge(rng: np.random.Generator, rows: int, cols: int, cw: float, ch: float, cells: int) -> list[Rect]:
    """A rows x cols grid with one double-width cell so the count is ``cells``."""
    rects: list[Rect] = []
    merged_row = int(rng.integers(0, rows))
    for r in range(rows):
        if r == merged_row:
            rects += [(0.0, r * ch, 2 * cw, ch)] + [(c * cw, r * ch, cw, ch) for c in range(2, cols)]
        else:
            rects += [(c * cw, r * ch, cw, ch) for c in range(cols)]
    return rects[:cells]


def _footprint(rng: np.random.Generator, kind: str, fill: float, inner_w: float, inner_h: float) -> tuple[float, float, float]:
    """(length, breadth, angle) of a pick object in an inner_w x inner_h compartment: long things lie
    along it, boxy things square to it, the rest at any angle."""
    long_side, short_side = max(inner_w, inner_h), min(inner_w, inner_h)
    axis_deg = 0.0 if inner_w >= inner_h else 90.0
    if kind == "glove":
        length, breadth = fill * long_side, min(fill * short_side, fill * long_side * 0.55)
        angle = axis_deg + float(rng.choice([0.0, 180.0])) + rng.uniform(-6, 6)
    elif kind in LONG_KINDS:
        length, breadth = fill * long_side * 1.15, min(short_side * 0.8, long_side * 0.2)
        angle = axis_deg + float(rng.choice([0.0, 180.0])) + rng.uniform(-4, 4)
    elif kind in ("cards", "notepad", "box", "toy_car", "wood", "block"):
        length, breadth = fill * long_side, fill * short_side * rng.uniform(0.7, 0.95)
        if kind == "block":
            length = breadth = fill * short_side
        angle = axis_deg + float(rng.choice([0.0, 180.0])) + rng.uniform(-6, 6)
    else:
        length = breadth = fill * short_side
        angle = float(rng.uniform(0, 360))
    return min(length, long_side * 0.95), min(breadth, short_side * 0.95), angle


def _fill_compartments(scene: Scene, rng: np.random.Generator, light: Light, params: dict[str, Any], kind: str,
                       rects: list[Rect], comp_polys: list[np.ndarray], px: Callable[[float, float], tuple[float, float]],
                       border: float, wall: float, scale: float) -> None:
    """One slot per compartment; a seeded subset holds a pick object, jittered inside it."""
    filled = choose_filled(rng, len(rects))
    for index, ((x, y, w, h), poly) in enumerate(zip(rects, comp_polys, strict=True)):
        region = poly_coverage(scene.shape, [poly]) >= 0.5
        cx, cy = px(border + x + w / 2, border + y + h / 2)
        inner_w, inner_h = (w - wall) * scale, (h - wall) * scale
        slot = scene.add_slot(region, center=[round(cx, 2), round(cy, 2)], size=[round(inner_w, 2), round(inner_h, 2)])
        if not filled[index]:
            continue
        fill = rand_float(rng, params.get("object_fill"), (0.6, 0.8))
        length, breadth, angle = _footprint(rng, kind, fill, inner_w, inner_h)
        long_side, short_side = max(inner_w, inner_h), min(inner_w, inner_h)
        jitter_u = max(0.0, long_side - length) * 0.25
        jitter_v = max(0.0, short_side - breadth) * 0.25
        du, dv = rng.uniform(-jitter_u, jitter_u), rng.uniform(-jitter_v, jitter_v)
        ox_, oy_ = (du, dv) if inner_w >= inner_h else (dv, du)
        sprite, obj_h, obj_params = draw_top(kind, rng, light, cx + ox_, cy + oy_, length, breadth, angle)
        add_pick(scene, slot, kind, sprite, obj_h * 0.5, obj_params)


def build(params: dict[str, Any], rng: np.random.Generator, light: Light, size: int, view_deg: float = 0.0,
          dr: SceneRandomizer | None = None) -> Scene:
    layout = str(params.get("layout", "grid"))
    cells = rand_int(rng, params.get("cells"), (2, 4))
    material = str(params.get("material", "plastic"))
    kind = str(params["object"])
    decor = params.get("decor")
    tray_w, tray_h, rects = _layout(rng, layout, cells)
    wall = rng.uniform(0.05, 0.09)
    border = wall * rng.uniform(1.0, 2.0)
    cab = 0.0
    if decor == "wheels":
        cab = tray_h * 0.45  # the vehicle's cab in front of the cargo compartments
    extent_w, extent_h = tray_w + 2 * border + cab, tray_h + 2 * border
    wheel_out = 0.12 * tray_h if decor == "wheels" else 0.0
    height, width, scale, ox, oy = canvas_for(extent_w, extent_h + 2 * wheel_out, size)
    oy += wheel_out * scale
    scene = Scene(height, width, light, rng, dr)
    color = material_color(rng, material)

    def px(x: float, y: float) -> tuple[float, float]:
        return ox + x * scale, oy + y * scale

    decor_cov = None
    if decor == "wheels":
        wheels = []
        for wx in (border + tray_w * 0.2, border + tray_w * 0.8, extent_w - cab * 0.5):
            for wy in (0.0, extent_h):
                wheels.append(rounded_rect_polygon(*px(wx, wy), 0.3 * tray_h * scale, 0.22 * tray_h * scale, 0.05 * scale))
        decor_cov = poly_coverage(scene.shape, wheels)
    body_poly = rounded_rect_polygon(
        *px(extent_w / 2, extent_h / 2), extent_w * scale, extent_h * scale, border * scale * rng.uniform(1.0, 2.5)
    )
    body = poly_coverage(scene.shape, [body_poly])
    silhouette = body if decor_cov is None else np.maximum(body, decor_cov)
    body_contact_shadow(scene, silhouette, 0.06 * scale)
    if decor_cov is not None:
        paint_body(scene, decor_cov, "plastic", (0.08, 0.08, 0.09), bevel_height(decor_cov, 0.06 * scale, 0.06 * scale), scale * 0.2)

    comp_polys = []
    for (x, y, w, h) in rects:
        cx, cy = px(border + x + w / 2, border + y + h / 2)
        comp_polys.append(rounded_rect_polygon(cx, cy, (w - wall) * scale, (h - wall) * scale, min(w, h) * scale * rng.uniform(0.05, 0.15)))
    compartments = poly_coverage(scene.shape, comp_polys)
    body_h = 0.08 * scale
    depth = 0.3 * scale
    wall_px = max(2.0, 0.07 * scale)
    comp_depth = bevel_height(compartments, wall_px, depth)
    height_map = bevel_height(body, 0.05 * scale, body_h) - comp_depth * compartments
    if decor == "wheels":
        cab_cov = poly_coverage(
            scene.shape,
            [
                rounded_rect_polygon(
                    *px(extent_w - border - cab / 2, extent_h / 2), cab * scale * 0.9, (extent_h - 2 * border) * scale, 0.1 * scale
                )
            ],
        )
        height_map = height_map + bevel_height(cab_cov, 0.12 * scale, 0.2 * scale)
    occlusion = 0.3 * (comp_depth / depth) * compartments
    paint_body(scene, body, material, color, height_map, scale * 0.4, occlusion)

    _fill_compartments(scene, rng, light, params, kind, rects, comp_polys, px, border, wall, scale)

    scene.params.update({
        "placement": {"layout": layout, "cells": cells, "material": material, "color": as_list(color),
                      "wall": round(wall, 4), "decor": decor, "scale_px": round(scale, 3),
                      "compartments": [[round(v, 4) for v in r] for r in rects]},
    })
    return scene
