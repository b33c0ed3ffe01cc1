"""Narrow slots seen from the front and above: a toaster (bread slices standing in its slots) and
a book holder (books standing between dividers). Each slot's mask is its opening on the top face;
the pick object rises out of it, its lower part hidden inside the placement object.

params: kind (toaster | book_holder), slots ([lo, hi]), material, object (bread | book).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from datagen.render.common import add_pick, body_contact_shadow, canvas_for, choose_filled, paint_body, rand_int
from datagen.render.draw import Color, Light, as_list, bevel_height, hsv, material_color, poly_coverage, rounded_rect_polygon
from datagen.render.objects import draw_upright
from datagen.render.randomize import SceneRandomizer
from datagen.render.scene import Scene, Sprite


def _clip_below(sprite: Sprite, y_cut: float) -> Sprite:
    """Hide the sprite below the scene row ``y_cut`` (the part inside the slot), antialiased."""
    rows = np.arange(sprite.alpha.shape[0], dtype=np.float32) + sprite.y0 + 0.5
    keep = np.clip(y_cut - rows + 0.5, 0.0, 1.0)[:, None]
    return Sprite(sprite.y0, sprite.x0, sprite.color, sprite.alpha * keep)


@dataclass(frozen=True)
class _Front:
    """The body in px: its left edge ``ox``, centre ``cx``, width ``w``, top face rows [top_y0, top_y1), front face down to front_y1."""

    ox: float
    cx: float
    w: float
    top_y0: float
    top_y1: float
    front_y1: float
    scale: float


def _paint_body(scene: Scene, f: _Front, kind: str, material: str, color: Color, painted: bool, radius: float) -> None:
    """The body's silhouette with rounded side edges and a brighter top face (a toaster stands on feet)."""
    cx, W, scale, top_y0, top_y1, front_y1 = f.cx, f.w, f.scale, f.top_y0, f.top_y1, f.front_y1
    silhouette = poly_coverage(scene.shape, [rounded_rect_polygon(cx, (top_y0 + front_y1) / 2, W, front_y1 - top_y0, radius)])
    top_face = poly_coverage(scene.shape, [rounded_rect_polygon(cx, (top_y0 + top_y1) / 2, W * 0.98, top_y1 - top_y0, radius * 0.8)])
    body_contact_shadow(scene, silhouette, 0.03 * scale, strength=0.35)
    if kind == "toaster":
        # feet and the contact shadow right under the body
        feet = poly_coverage(
            scene.shape, [rounded_rect_polygon(cx + s * W * 0.38, front_y1, W * 0.1, 0.05 * scale, 0.01 * scale) for s in (-1, 1)]
        )
        paint_body(scene, feet, "plastic", (0.08, 0.08, 0.08), bevel_height(feet, 2, 2), scale * 0.1)
    xx = np.arange(scene.width, dtype=np.float32)
    across = np.clip((xx - cx) / (W / 2), -1, 1)
    cyl = (np.sqrt(np.clip(1 - across ** 8, 0, 1)) * 0.15 * scale)[None, :].repeat(scene.height, 0)  # rounded side edges
    hmap = cyl * silhouette + bevel_height(silhouette, 0.04 * scale, 0.03 * scale) + top_face * 0.06 * scale
    paint_body(scene, silhouette, "metal" if (kind == "toaster" and not painted) else material, color, hmap.astype(np.float32), scale * 0.4)
    # the top face faces up: a touch brighter
    scene.paint(np.broadcast_to(np.float32((1, 1, 1)), scene.shape + (3,)), top_face * 0.12)


def _toaster_slots(scene: Scene, f: _Front, count: int, front_h: float) -> list[tuple[float, float, float, float]]:
    """2 or 4 slots in the top face (x, y, length, thickness), and the lever, knob and brand on the front."""
    cx, W, scale, top_y0, top_y1 = f.cx, f.w, f.scale, f.top_y0, f.top_y1
    slots_geo = []
    rows, cols = (2, 1) if count == 2 else (2, 2)
    slot_len = W * (0.78 if cols == 1 else 0.38)
    slot_th = (top_y1 - top_y0) * 0.16
    for r in range(rows):
        for c in range(cols):
            sx = cx if cols == 1 else cx + (c - 0.5) * W * 0.45
            sy = top_y0 + (top_y1 - top_y0) * (0.32 + 0.38 * r)
            slots_geo.append((sx, sy, slot_len, slot_th))
    lever = poly_coverage(
        scene.shape, [rounded_rect_polygon(cx + W * 0.42, top_y1 + front_h * scale * 0.3, W * 0.08, 0.04 * scale, 0.01 * scale)]
    )
    knob = poly_coverage(
        scene.shape, [rounded_rect_polygon(cx + W * 0.42, top_y1 + front_h * scale * 0.7, W * 0.06, W * 0.06, W * 0.03)]
    )
    trim = np.maximum(lever, knob)
    paint_body(scene, trim, "plastic", (0.1, 0.1, 0.1), bevel_height(trim, 2.0, 3.0), scale * 0.1)
    brand = poly_coverage(scene.shape, [rounded_rect_polygon(cx, top_y1 + front_h * scale * 0.5, W * 0.16, 0.03 * scale, 0.01 * scale)])
    scene.paint(np.broadcast_to(np.float32((0.85, 0.85, 0.87)), scene.shape + (3,)), brand * 0.8)
    return slots_geo


def _holder_slots(scene: Scene, f: _Front, count: int, rise: float, material: str,
                  color: Color) -> list[tuple[float, float, float, float]]:
    """``count`` slots in a row (x, y, length, thickness), with dividers rising above the base."""
    ox, W, scale, top_y0, top_y1 = f.ox, f.w, f.scale, f.top_y0, f.top_y1
    pitch = W / (count + 0.6)
    slots_geo = []
    for k in range(count):
        sx = ox + (0.3 + k + 0.5) * pitch
        slots_geo.append((sx, (top_y0 + top_y1) / 2, pitch * 0.55, (top_y1 - top_y0) * 0.7))
    dividers = [
        rounded_rect_polygon(
            ox + (0.3 + k) * pitch,
            top_y0 - rise * scale * 0.2 + (top_y1 - top_y0) * 0.5,
            pitch * 0.2,
            rise * scale * 0.4 + (top_y1 - top_y0),
            pitch * 0.05,
        )
        for k in range(count + 1)
    ]
    div = poly_coverage(scene.shape, dividers)
    paint_body(scene, div, material, tuple(np.asarray(color) * 0.95), bevel_height(div, pitch * 0.05, pitch * 0.05), scale * 0.3)
    return slots_geo


def _paint_openings(scene: Scene, slots_geo: list[tuple[float, float, float, float]], kind: str) -> list[np.ndarray]:
    """The dark slot openings; returns their polygons."""
    openings = []
    for (sx, sy, length, thick) in slots_geo:
        poly = (
            rounded_rect_polygon(sx, sy, length, thick, thick * 0.45)
            if kind == "toaster"
            else rounded_rect_polygon(sx, sy, length, thick, thick * 0.15)
        )
        openings.append(poly)
    opening_cov = poly_coverage(scene.shape, openings)
    inside = np.broadcast_to(np.float32((0.05, 0.045, 0.04)), scene.shape + (3,))
    scene.paint(inside, opening_cov)
    return openings


def _fill_slots(scene: Scene, rng: np.random.Generator, light: Light, f: _Front, slots_geo: list[tuple[float, float, float, float]],
                openings: list[np.ndarray], obj: str, rise: float) -> None:
    """One slot per opening; the filled ones hold a standing object whose lower part is hidden inside."""
    scale, top_y0, top_y1 = f.scale, f.top_y0, f.top_y1
    filled = choose_filled(rng, len(slots_geo))
    order = sorted(range(len(slots_geo)), key=lambda i: slots_geo[i][1])  # back slots first (z order)
    for index in order:
        sx, sy, length, thick = slots_geo[index]
        region = poly_coverage(scene.shape, [openings[index]]) >= 0.5
        slot = scene.add_slot(region, center=[round(sx, 2), round(sy, 2)], size=[round(length, 2), round(thick, 2)])
        if not filled[index]:
            continue
        if obj == "bread":
            visible = rise * scale * rng.uniform(0.8, 1.0)
            h = visible / rng.uniform(0.55, 0.7)  # the rest of the slice is inside the toaster
            w = length * rng.uniform(0.75, 0.9)
            lean = float(rng.uniform(-2, 2))
        else:
            visible = rise * scale * rng.uniform(0.75, 1.0) + (sy - top_y0)
            h = visible + thick + (top_y1 - sy)
            w = length * rng.uniform(0.85, 0.98)
            lean = float(rng.uniform(-1.5, 1.5))
        sprite, obj_params = draw_upright(obj, rng, light, sx + rng.uniform(-0.03, 0.03) * length, sy + (h - visible), h, w, lean)
        sprite = _clip_below(sprite, sy + thick * 0.1)
        add_pick(scene, slot, obj, sprite, 0.0, obj_params, cast_shadow=False)


def build(params: dict[str, Any], rng: np.random.Generator, light: Light, size: int, view_deg: float = 0.0,
          dr: SceneRandomizer | None = None) -> Scene:
    kind = str(params.get("kind", "toaster"))
    count = rand_int(rng, params.get("slots"), (2, 4))
    material = str(params.get("material", "metal"))
    obj = str(params["object"])
    if kind == "toaster":
        count = 2 if count < 4 else 4
        body_w, front_h, top_h, rise = 1.0, rng.uniform(0.5, 0.62), rng.uniform(0.22, 0.3), rng.uniform(0.22, 0.4)
    else:
        body_w, front_h, top_h, rise = 0.16 * count + 0.1, rng.uniform(0.12, 0.18), rng.uniform(0.12, 0.18), rng.uniform(0.55, 0.8)
    extent_w, extent_h = body_w, front_h + top_h + rise + 0.04
    height, width, scale, ox, oy = canvas_for(extent_w, extent_h, size)
    scene = Scene(height, width, light, rng, dr)
    painted = kind == "toaster" and rng.random() < 0.5
    color = hsv(rng.uniform(0, 1), rng.uniform(0.4, 0.8), rng.uniform(0.45, 0.85)) if painted else material_color(rng, material)
    if kind == "book_holder":
        color = material_color(rng, material)

    top_y0 = oy + rise * scale  # top face from top_y0 to top_y1, front face below
    top_y1 = top_y0 + top_h * scale
    front = _Front(ox, ox + body_w * scale / 2, body_w * scale, top_y0, top_y1, top_y1 + front_h * scale, scale)
    radius = min(0.12 * scale, top_h * scale * 0.8) if kind == "toaster" else 0.02 * scale
    _paint_body(scene, front, kind, material, color, painted, radius)
    if kind == "toaster":
        slots_geo = _toaster_slots(scene, front, count, front_h)
    else:
        slots_geo = _holder_slots(scene, front, count, rise, material, color)
    openings = _paint_openings(scene, slots_geo, kind)
    _fill_slots(scene, rng, light, front, slots_geo, openings, obj, rise)

    placement = {"kind": kind, "slots": len(slots_geo), "material": material, "color": as_list(color), "painted": bool(painted),
                 "front_h": round(front_h, 4), "top_h": round(top_h, 4), "rise": round(rise, 4), "scale_px": round(scale, 3)}
    scene.params.update({"placement": placement})
    return scene
