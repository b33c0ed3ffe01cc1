"""Holders seen from the front and above: pen cups (one or several tubes), vases, baskets, bowls.
Each opening is a slot whose mask is the opening ellipse; the pick object (pen, utensil, plant,
flower) stands in it, hidden behind the front wall below the rim.

params: kind (pen_cup | vase | basket | bowl), openings ([lo, hi]), material, object.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from datagen.render.common import add_pick, body_contact_shadow, canvas_for, choose_filled, paint_body, rand_int
from datagen.render.draw import Light, as_list, ellipse_polygon, material_color, poly_coverage
from datagen.render.objects import draw_upright
from datagen.render.randomize import SceneRandomizer
from datagen.render.scene import Scene, Sprite


def _profile(kind: str, rng: np.random.Generator, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Radius (fraction of the max radius) along the height, t = 0 at the rim, 1 at the bottom."""
    t = np.linspace(0.0, 1.0, n)
    if kind == "vase":
        neck = rng.uniform(0.35, 0.55)
        belly = rng.uniform(0.55, 0.8)
        r = neck + (1 - neck) * np.sin(np.clip(t / belly, 0, 1) * np.pi / 2) ** 2
        r = np.where(t > belly, 1 - (t - belly) / (1 - belly) * rng.uniform(0.1, 0.3), r)
    elif kind == "bowl":
        r = np.sqrt(np.clip(1 - t ** 2, 0.05, 1)) * 0.95 + 0.05
    else:  # straight or slightly tapered tube
        r = 1 - rng.uniform(0.0, 0.12) * t
    return t, r


def _fill_openings(scene: Scene, rng: np.random.Generator, light: Light, obj: str, kind: str, containers: list[tuple],
                   openings: list[np.ndarray], fronts: list[np.ndarray], heights: np.ndarray, radii: np.ndarray,
                   scale: float) -> None:
    """One slot per opening; a filled one holds a standing object, hidden below the rim outside the opening."""
    count = len(containers)
    filled = choose_filled(rng, count)
    for k, (cx, rim_y, neck, *_rest) in enumerate(containers):
        slot = scene.add_slot(openings[k] >= 0.5, center=[round(cx, 2), round(rim_y, 2)], radius=round(neck, 2), kind=kind)
        if not filled[k]:
            continue
        depth_px = heights[k] * scale * 0.6
        rx = radii[k] * scale
        # how far the object rises above the rim: tall holders hide more of it, bowls less
        reach = max(heights[k] * scale, 1.6 * rx)
        if obj == "pen":
            h, w = reach * rng.uniform(0.5, 0.8) + depth_px, max(neck * rng.uniform(0.12, 0.18), rx * 0.1)
        elif obj == "utensil":
            h, w = reach * rng.uniform(0.6, 0.9) + depth_px, max(neck * rng.uniform(0.15, 0.22), rx * 0.12)
        else:
            h, w = reach * rng.uniform(0.8, 1.1) + depth_px, rx * rng.uniform(0.5, 0.8)
        bx = cx + rng.uniform(-0.35, 0.35) * neck
        by = rim_y + depth_px
        lean = float(rng.uniform(-18, 18))
        sprite, obj_params = draw_upright(obj, rng, light, bx, by, h, w, lean)
        # hide what is below the rim outside the opening (inside the container or behind its wall)
        alpha = sprite.alpha.copy()
        ya, xa = max(sprite.y0, 0), max(sprite.x0, 0)
        yb, xb = min(sprite.y0 + alpha.shape[0], scene.height), min(sprite.x0 + alpha.shape[1], scene.width)
        alpha[ya - sprite.y0:yb - sprite.y0, xa - sprite.x0:xb - sprite.x0] *= 1.0 - fronts[k][ya:yb, xa:xb]
        add_pick(scene, slot, obj, Sprite(sprite.y0, sprite.x0, sprite.color, alpha), 0.0, obj_params, cast_shadow=False)


def build(params: dict[str, Any], rng: np.random.Generator, light: Light, size: int, view_deg: float = 0.0,
          dr: SceneRandomizer | None = None) -> Scene:
    kind = str(params.get("kind", "pen_cup"))
    count = rand_int(rng, params.get("openings"), (1, 3))
    material = str(params.get("material", "ceramic"))
    obj = str(params["object"])
    ellipse_k = rng.uniform(0.28, 0.4)  # opening ry / rx: how steeply we look down
    radii = rng.uniform(0.85, 1.15, count) * (0.5 if kind != "bowl" else 0.9)
    if kind == "basket":
        radii = np.full(count, rng.uniform(0.45, 0.6))
    heights = {"pen_cup": rng.uniform(1.6, 2.3, count), "vase": rng.uniform(2.0, 2.8, count),
               "basket": np.full(count, rng.uniform(1.0, 1.4)), "bowl": np.full(count, rng.uniform(0.6, 0.8))}[kind]
    if kind == "pen_cup" and count > 1:
        heights = heights * rng.uniform(0.7, 1.0, count)
    gap = 0.0 if kind == "basket" else rng.uniform(-0.05, 0.1)
    obj_rise = float(heights.max()) * (1.0 if obj in ("pen", "utensil") else 1.2)
    extent_w = float(2 * radii.sum() + gap * (count - 1)) + 0.4
    extent_h = float(heights.max() + obj_rise + 2 * ellipse_k * radii.max())
    height, width, scale, ox, oy = canvas_for(extent_w, extent_h, size)
    scene = Scene(height, width, light, rng, dr)
    color = material_color(rng, material)
    floor_y = oy + extent_h * scale - ellipse_k * radii.max() * scale  # all containers stand on one line

    xx = np.arange(scene.width, dtype=np.float32)
    containers = []
    x_cursor = ox + 0.2 * scale
    for k in range(count):
        rx = radii[k] * scale
        cx = x_cursor + rx
        x_cursor += 2 * rx + gap * scale
        rim_y = floor_y - heights[k] * scale
        t, prof = _profile(kind, rng)
        ys = rim_y + t * (floor_y - rim_y)
        left = np.stack([cx - prof * rx, ys], 1)
        right = np.stack([cx + prof * rx, ys], 1)[::-1]
        bottom = ellipse_polygon(cx, floor_y, prof[-1] * rx, prof[-1] * rx * ellipse_k)
        neck = prof[0] * rx
        rim = ellipse_polygon(cx, rim_y, neck, neck * ellipse_k)
        containers.append((cx, rim_y, neck, np.concatenate([left, right]), bottom, rim, ys, prof * rx))
    outline = poly_coverage(scene.shape, [c[3] for c in containers] + [c[4] for c in containers] + [c[5] for c in containers])
    body_contact_shadow(scene, outline, 0.04 * scale, strength=0.35)
    # cylinder-like shading: the height across each container's local radius
    hmap = np.zeros(scene.shape, np.float32)
    yy = np.arange(scene.height, dtype=np.float32)
    for (cx, _rim_y, _neck, _side, _bottom, _rim, ys, rads) in containers:
        local_r = np.interp(yy, ys, rads, left=rads[0], right=rads[-1])[:, None]
        across = (xx[None, :] - cx) / np.maximum(local_r, 1.0)
        hmap = np.maximum(hmap, np.sqrt(np.clip(1 - across ** 2, 0, 1)) * local_r * 0.8)
    paint_body(scene, outline, material, color, hmap, scale * 0.3)

    openings, fronts = [], []
    for (cx, rim_y, neck, _side, _bottom, rim, _ys, _rads) in containers:
        wall = max(1.5, neck * 0.09)
        lip = poly_coverage(scene.shape, [rim])
        inner_poly = ellipse_polygon(cx, rim_y, neck - wall, (neck - wall) * ellipse_k)
        inner = poly_coverage(scene.shape, [inner_poly])
        # rim: a bright lip ring; inside: dark, lit a little on the far (upper) wall
        scene.paint(
            np.broadcast_to(np.clip(np.asarray(color, np.float32) * 1.15 + 0.05, 0, 1), scene.shape + (3,)), np.clip(lip - inner, 0, 1)
        )
        rows = ((yy - (rim_y - (neck - wall) * ellipse_k)) / max(1.0, 2 * (neck - wall) * ellipse_k)).clip(0, 1)[:, None]
        inside = np.asarray(color, np.float32) * (0.45 - 0.3 * rows[..., None]) * np.ones((1, scene.width, 1), np.float32)
        scene.paint(inside, inner)
        openings.append(inner)
        # what hides an object standing in this opening: below the rim's centre line it is seen only
        # through the opening (the front wall hides the rest, and so does the body around a leaning stem)
        below = np.clip(yy[:, None] - rim_y + 0.5, 0.0, 1.0) * np.ones((1, scene.width), np.float32)
        fronts.append((below * (1.0 - inner)).astype(np.float32))

    _fill_openings(scene, rng, light, obj, kind, containers, openings, fronts, heights, radii, scale)

    scene.params.update({"placement": {"kind": kind, "openings": count, "material": material, "color": as_list(color),
                                       "radii": [round(float(r), 4) for r in radii], "heights": [round(float(h), 4) for h in heights],
                                       "ellipse_k": round(float(ellipse_k), 4), "scale_px": round(scale, 3)}})
    return scene
