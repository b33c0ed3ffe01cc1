"""Flat seats seen from above: coasters, saucers, a serving board with round recesses, books lying
flat. Each seat is a slot whose mask is the seat region (coaster top, saucer well, board recess,
book cover); the pick object (cup, mug, glass, can, pen) rests on it.

params: seat (coaster | saucer | board | book), seats ([lo, hi]), material, object.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from datagen.render.common import add_pick, body_contact_shadow, canvas_for, choose_filled, paint_body, rand_int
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
from datagen.render.objects import draw_top
from datagen.render.randomize import SceneRandomizer
from datagen.render.scene import Scene


def _paint_board(scene: Scene, board_box: tuple[float, float, float, float, float], centers: list[tuple[float, float]],
                 sw: float, scale: float, material: str, color: Color) -> list[np.ndarray]:
    """A serving board (with a handle when ``handle`` > 0) and its round recesses, the seats."""
    ox, oy, extent_w, extent_h, handle = board_box
    board = poly_coverage(
        scene.shape,
        [
            rounded_rect_polygon(
                ox + (extent_w - handle) * scale / 2,
                oy + extent_h * scale / 2,
                (extent_w - handle) * scale,
                extent_h * scale,
                0.12 * scale,
            )
        ],
    )
    if handle:
        hx = ox + (extent_w - handle / 2 - 0.02) * scale
        grip = poly_coverage(
            scene.shape, [rounded_rect_polygon(hx, oy + extent_h * scale / 2, handle * scale * 1.1, 0.35 * scale, 0.15 * scale)]
        )
        hole = poly_coverage(scene.shape, [ellipse_polygon(hx + 0.05 * scale, oy + extent_h * scale / 2, 0.07 * scale, 0.07 * scale)])
        board = np.clip(np.maximum(board, grip) - hole, 0, 1)
    recesses = poly_coverage(scene.shape, [ellipse_polygon(cx, cy, sw * 0.46, sw * 0.46) for cx, cy in centers])
    body_contact_shadow(scene, board, 0.05 * scale)
    depth = 0.03 * scale
    hmap = bevel_height(board, 0.05 * scale, 0.06 * scale) - bevel_height(recesses, 0.03 * scale, depth) * recesses
    paint_body(scene, board, material, color, hmap, scale * 0.4, 0.15 * recesses)
    return [poly_coverage(scene.shape, [ellipse_polygon(cx, cy, sw * 0.46, sw * 0.46)]) >= 0.5 for cx, cy in centers]


def _paint_book(scene: Scene, rng: np.random.Generator, cx: float, cy: float, sw: float, sh: float, scale: float) -> np.ndarray:
    """A book lying flat (pages under a slightly smaller cover with a title band); the seat is its cover."""
    book_color = hsv(rng.uniform(0, 1), rng.uniform(0.3, 0.8), rng.uniform(0.3, 0.85))
    angle = rng.uniform(-5, 5)
    pages = poly_coverage(
        scene.shape, [rounded_rect_polygon(cx + 0.01 * scale, cy + 0.01 * scale, sw, sh, 0.01 * scale, angle)]
    )
    cover = poly_coverage(
        scene.shape, [rounded_rect_polygon(cx - 0.015 * scale, cy - 0.01 * scale, sw * 0.98, sh * 0.985, 0.02 * scale, angle)]
    )
    body_contact_shadow(scene, pages, 0.08 * scale)
    paint_body(scene, pages, "paper", (0.93, 0.9, 0.82), bevel_height(pages, 0.02 * scale, 0.04 * scale), scale * 0.1)
    paint_body(scene, cover, "paper", book_color, bevel_height(cover, 0.02 * scale, 0.05 * scale), scale * 0.3)
    title = poly_coverage(scene.shape, [rounded_rect_polygon(cx, cy - sh * 0.25, sw * 0.6, sh * 0.08, 0.01 * scale, angle)])
    scene.paint(np.broadcast_to(np.float32((0.92, 0.88, 0.7)), scene.shape + (3,)), title * 0.85)
    return cover >= 0.5


def _paint_round_seat(scene: Scene, rng: np.random.Generator, index: int, box: tuple[float, float, float, float], scale: float,
                      seat: str, square: bool, material: str, color: Color) -> np.ndarray:
    """A coaster (round or square; its top is the seat) or a saucer (its raised ring is the seat)."""
    cx, cy, sw, sh = box
    poly = rounded_rect_polygon(cx, cy, sw, sh, 0.12 * sw) if square else ellipse_polygon(cx, cy, sw / 2, sh / 2)
    cov = poly_coverage(scene.shape, [poly])
    body_contact_shadow(scene, cov, 0.03 * scale)
    if seat == "saucer":
        well = poly_coverage(scene.shape, [ellipse_polygon(cx, cy, sw * 0.26, sw * 0.26)])
        ring = poly_coverage(scene.shape, [ellipse_polygon(cx, cy, sw * 0.3, sw * 0.3)])
        hmap = (
            dome_height(cov, sw * 0.12, sw * 0.04)
            + 0.6 * bevel_height(ring, sw * 0.02, sw * 0.02)
            - bevel_height(well, sw * 0.03, sw * 0.03)
        )
        paint_body(scene, cov, "ceramic", color, hmap, scale * 0.3)
        return ring >= 0.5
    hmap = bevel_height(cov, 0.025 * scale, 0.04 * scale)
    paint_body(
        scene, cov, material, material_color(rng, material) if index and rng.random() < 0.3 else color, hmap, scale * 0.3
    )
    return cov >= 0.5


def _place_object(scene: Scene, slot: Any, rng: np.random.Generator, light: Light, kind: str, seat: str,
                  box: tuple[float, float, float, float], view_deg: float) -> None:
    """The pick object on its seat: a pen lies across it, anything else stands on it."""
    cx, cy, sw, sh = box
    if kind == "pen":
        length = sh * rng.uniform(0.6, 0.85)
        pen_x, pen_y = cx + rng.uniform(-0.05, 0.05) * sw, cy + rng.uniform(-0.05, 0.05) * sh
        sprite, obj_h, obj_params = draw_top(kind, rng, light, pen_x, pen_y, length, length * 0.09, float(rng.uniform(30, 150)))
    else:
        diameter = {"saucer": 0.62, "board": 0.88}.get(seat, rng.uniform(0.62, 0.82)) * sw
        if kind == "mug":
            diameter *= 1.2  # the mug's footprint includes its handle
        jitter = 0.04 * sw if seat == "coaster" else 0.01 * sw
        style: dict[str, Any] = {"style": "ceramic"} if kind == "cup" else {}
        # seen from the front and above, a standing object's top rises above its base; the
        # scene is squashed by cos(view) afterwards, so pre-scale the rise by 1 / cos(view)
        tall = {"mug": 0.9, "cup": 0.7, "glass": 1.2, "can": 1.6}.get(kind, 0.0) * diameter * (0.85 if kind == "mug" else 1.0)
        rise = tall * float(np.tan(np.deg2rad(view_deg)))
        style["rise"] = rise
        bx, by = cx + rng.uniform(-jitter, jitter), cy + rng.uniform(-jitter, jitter)
        sprite, obj_h, obj_params = draw_top(kind, rng, light, bx, by - rise, diameter, diameter, float(rng.uniform(0, 360)), **style)
    add_pick(scene, slot, kind, sprite, obj_h, obj_params)


def build(params: dict[str, Any], rng: np.random.Generator, light: Light, size: int, view_deg: float = 0.0,
          dr: SceneRandomizer | None = None) -> Scene:
    seat = str(params.get("seat", "coaster"))
    count = rand_int(rng, params.get("seats"), (2, 3))
    material = str(params.get("material", "cork"))
    kind = str(params["object"])
    if seat == "coaster" and rng.random() < 0.4:
        material = str(rng.choice(["cork", "wood", "ceramic", "fabric", "silicone"]))
    color = material_color(rng, material)
    square = seat == "coaster" and rng.random() < 0.4
    if seat == "book":
        seat_w, seat_h, gap = rng.uniform(0.7, 0.85), 1.0, rng.uniform(0.04, 0.12)
    else:
        seat_w = seat_h = 1.0
        gap = rng.uniform(0.08, 0.25) if seat != "board" else rng.uniform(0.15, 0.3)
    rows = 2 if (seat == "coaster" and count == 4 and rng.random() < 0.5) else 1
    cols = int(np.ceil(count / rows))
    pad = 0.2 if seat == "board" else 0.0
    handle = 0.35 if (seat == "board" and rng.random() < 0.6) else 0.0
    extent_w = cols * seat_w + (cols - 1) * gap + 2 * pad + handle
    extent_h = rows * seat_h + (rows - 1) * gap + 2 * pad
    # mugs' handles and cups reach past their seats
    over = 0.25 if kind in ("mug", "cup") else 0.08
    over += {"can": 1.6, "glass": 1.2, "mug": 0.8, "cup": 0.6}.get(kind, 0.0) * 0.9 * float(np.tan(np.deg2rad(view_deg)))
    height, width, scale, ox, oy = canvas_for(extent_w + 2 * over, extent_h + 2 * over, size)
    ox, oy = ox + over * scale, oy + over * scale
    scene = Scene(height, width, light, rng, dr)

    centers = [(ox + (pad + c * (seat_w + gap) + seat_w / 2) * scale, oy + (pad + r * (seat_h + gap) + seat_h / 2) * scale)
               for r in range(rows) for c in range(cols)][:count]
    sw, sh = seat_w * scale, seat_h * scale
    if seat == "board":
        board_box = (ox, oy, extent_w, extent_h, handle)
        seat_regions = _paint_board(scene, board_box, centers, sw, scale, material, color)
    else:
        seat_regions = []
        for index, (cx, cy) in enumerate(centers):
            if seat == "book":
                seat_regions.append(_paint_book(scene, rng, cx, cy, sw, sh, scale))
            else:
                seat_regions.append(_paint_round_seat(scene, rng, index, (cx, cy, sw, sh), scale, seat, square, material, color))

    filled = choose_filled(rng, count)
    for index, ((cx, cy), region) in enumerate(zip(centers, seat_regions, strict=True)):
        slot = scene.add_slot(region, center=[round(cx, 2), round(cy, 2)], seat=seat)
        if filled[index]:
            _place_object(scene, slot, rng, light, kind, seat, (cx, cy, sw, sh), view_deg)

    placement = {"seat": seat, "view_deg": round(float(view_deg), 3), "seats": count, "rows": rows, "material": material,
                 "color": as_list(color), "square": bool(square), "handle": round(handle, 3), "scale_px": round(scale, 3)}
    scene.params.update({"placement": placement})
    return scene
