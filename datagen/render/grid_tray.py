"""Grid trays seen from above: rows x cols of round or square cavities (egg carton, muffin tray,
ice tray, pill organizer, bead box, ...). Each cavity is a slot; its mask is the cavity opening.

params: cavity (round | square), rows, cols ([lo, hi]), material, object, object_fill ([lo, hi]:
object size / cavity size).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from datagen.render.common import add_pick, body_contact_shadow, canvas_for, choose_filled, paint_body, rand_float, rand_int
from datagen.render.draw import Light, as_list, bevel_height, dome_height, ellipse_polygon, material_color, poly_coverage, rounded_rect_polygon
from datagen.render.objects import LONG_KINDS, draw_top
from datagen.render.scene import Scene


def build(params: dict[str, Any], rng: np.random.Generator, light: Light, size: int) -> Scene:
    rows = rand_int(rng, params.get("rows"), (2, 3))
    cols = rand_int(rng, params.get("cols"), (3, 5))
    if rng.random() < 0.3 and rows != cols:  # sometimes the tray lies the other way round
        rows, cols = cols, rows
    cavity = str(params.get("cavity", "round"))
    material = str(params.get("material", "plastic"))
    kind = str(params["object"])
    border = rng.uniform(0.15, 0.4)
    opening = rng.uniform(0.74, 0.88)  # cavity size / pitch
    extent_w, extent_h = cols + 2 * border, rows + 2 * border
    height, width, scale, ox, oy = canvas_for(extent_w, extent_h, size)
    scene = Scene(height, width, light, rng)
    color = material_color(rng, material)
    corner = rng.uniform(0.1, 0.35) * scale

    body = poly_coverage(scene.shape, [rounded_rect_polygon(ox + extent_w * scale / 2, oy + extent_h * scale / 2, extent_w * scale, extent_h * scale, corner)])
    body_h = 0.08 * scale
    body_contact_shadow(scene, body, body_h * 0.5)

    pitch = scale
    cell_px = opening * pitch
    cavity_polys, centers = [], []
    for r in range(rows):
        for c in range(cols):
            cx = ox + (border + c + 0.5) * pitch
            cy = oy + (border + r + 0.5) * pitch
            centers.append((cx, cy))
            if cavity == "round":
                cavity_polys.append(ellipse_polygon(cx, cy, cell_px / 2, cell_px / 2))
            else:
                cavity_polys.append(rounded_rect_polygon(cx, cy, cell_px, cell_px, cell_px * rng.uniform(0.08, 0.25)))
    cavities = poly_coverage(scene.shape, cavity_polys)
    depth = 0.35 * cell_px
    if cavity == "round":
        cavity_depth = dome_height(cavities, cell_px / 2, depth)  # bowl
    else:
        cavity_depth = bevel_height(cavities, cell_px * 0.22, depth)  # steep walls, flat floor
    height_map = bevel_height(body, 0.12 * scale, body_h) - cavity_depth * cavities
    if cavity == "round" and material == "cardboard":
        # the raised cones between the cups of a moulded egg carton
        posts = [ellipse_polygon(ox + (border + c) * pitch, oy + (border + r) * pitch, pitch * 0.16, pitch * 0.16) for r in range(1, rows) for c in range(1, cols)]
        if posts:
            post_cov = poly_coverage(scene.shape, posts)
            height_map = height_map + dome_height(post_cov, pitch * 0.16, pitch * 0.12)
    occlusion = 0.35 * (cavity_depth / depth) * cavities
    paint_body(scene, body, material, color, height_map, scale * 0.5, occlusion)

    filled = choose_filled(rng, len(centers))
    fill_lo_hi = params.get("object_fill", [0.7, 0.85])
    for index, ((cx, cy), poly) in enumerate(zip(centers, cavity_polys)):
        region = poly_coverage(scene.shape, [poly]) >= 0.5
        slot = scene.add_slot(region, center=[round(cx, 2), round(cy, 2)], size=round(cell_px, 2), shape=cavity, row=index // cols, col=index % cols)
        if not filled[index]:
            continue
        fill = rand_float(rng, fill_lo_hi, (0.7, 0.85))
        length = width_ = fill * cell_px
        if kind in LONG_KINDS:
            width_ = length * 0.4
        jitter = (1.0 - fill) * cell_px * 0.25
        angle = float(rng.uniform(0, 360))
        sprite, obj_h, obj_params = draw_top(kind, rng, light, cx + rng.uniform(-jitter, jitter), cy + rng.uniform(-jitter, jitter), length, width_, angle)
        # an object sitting in a cavity sticks out less: the cavity hides part of its height
        add_pick(scene, slot, kind, sprite, obj_h * 0.4, obj_params)

    scene.params.update({
        "placement": {"rows": rows, "cols": cols, "cavity": cavity, "material": material, "color": as_list(color),
                      "border": round(border, 4), "opening": round(opening, 4), "pitch_px": round(pitch, 3)},
    })
    return scene
