"""Small round and flat things seen from above: beads, coins, pills, capsules, jewelry, keys."""
from __future__ import annotations

from typing import Any

import numpy as np

from datagen.render.draw import (
    Color,
    as_list,
    bevel_height,
    capsule_polygon,
    ellipse_polygon,
    hsv,
    rounded_rect_polygon,
)
from datagen.render.objects.patch import Patch, axis_frame


def draw_disc(p: Patch, cx: float, cy: float, r: float, color: Color, bevel: float, spec: float, shin: float = 25.0) -> np.ndarray:
    cov = p.cover(ellipse_polygon(cx, cy, r, r))
    p.part(cov, color, height=bevel_height(cov, bevel, bevel), specular=spec, shininess=shin)
    return cov


def draw_ring(p: Patch, cx: float, cy: float, r_out: float, r_in: float) -> np.ndarray:
    return np.clip(p.cover(ellipse_polygon(cx, cy, r_out, r_out)) - p.cover(ellipse_polygon(cx, cy, r_in, r_in)), 0, 1)


def draw_bead(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    color = hsv(rng.uniform(0, 1), rng.uniform(0.5, 1.0), rng.uniform(0.6, 1.0))
    r = min(L, W) / 2
    cov = p.cover(ellipse_polygon(cx, cy, r, r))
    p.part(cov, color, height=p.ellipse_height(cx, cy, r, r, 0.0, r), specular=0.55, shininess=40)
    p.part(p.cover(ellipse_polygon(cx, cy, r * 0.22, r * 0.22)), tuple(np.asarray(color) * 0.3), dome=-r * 0.2, specular=0.0)
    return {"color": as_list(color)}


def draw_coin(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    metal = str(rng.choice(["gold", "silver", "copper"]))
    color = {"gold": hsv(0.12, 0.55, 0.85), "silver": hsv(0.6, 0.05, 0.8), "copper": hsv(0.06, 0.6, 0.7)}[metal]
    r = min(L, W) / 2
    draw_disc(p, cx, cy, r, color, r * 0.12, 0.5, 30)
    p.part(draw_ring(p, cx, cy, r * 0.84, r * 0.78), tuple(np.asarray(color) * 0.8), dome=-1.0, specular=0.3)
    p.part(p.cover(ellipse_polygon(cx, cy, r * 0.35, r * 0.25, ang)), tuple(np.asarray(color) * 0.92), dome=r * 0.3, specular=0.4)
    return {"metal": metal}


def draw_pill(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    if rng.random() < 0.5:
        color = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.4), rng.uniform(0.85, 1.0))
        r = min(L, W) / 2 * 0.8
        draw_disc(p, cx, cy, r, color, r * 0.5, 0.15)
        line = p.cover(rounded_rect_polygon(cx, cy, 1.9 * r, max(1.0, r * 0.12), 0, ang))
        p.flat(line * 0.5, tuple(np.asarray(color) * 0.7))
        return {"shape": "tablet", "color": as_list(color)}
    return draw_capsule(p, cx, cy, L, W, ang, rng)


def draw_capsule(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    c1 = hsv(rng.uniform(0, 1), rng.uniform(0.5, 0.9), rng.uniform(0.6, 0.95))
    c2 = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.6), rng.uniform(0.8, 1.0))
    length, r = max(L, W) * 0.9, min(L, W) * 0.28
    a = np.deg2rad(ang)
    dx, dy = np.cos(a) * (length / 2 - r), np.sin(a) * (length / 2 - r)
    half1 = p.cover(capsule_polygon(cx - dx, cy - dy, cx, cy, r))
    half2 = p.cover(capsule_polygon(cx, cy, cx + dx, cy + dy, r))
    p.part(half2, c2, dome=r, specular=0.4)
    p.part(half1, c1, dome=r, specular=0.4)
    return {"shape": "capsule", "colors": [as_list(c1), as_list(c2)]}


def draw_jewelry(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2 * 0.8
    metal = (0.9, 0.75, 0.35) if rng.random() < 0.55 else (0.82, 0.83, 0.86)
    band = draw_ring(p, cx, cy, r, r * 0.72)
    p.part(band, metal, dome=r * 0.14, specular=0.8, shininess=40)
    gem = hsv(float(rng.choice([0.0, 0.33, 0.6, 0.8])), rng.uniform(0.5, 0.9), rng.uniform(0.6, 1.0))
    a = np.deg2rad(ang)
    gx, gy = cx + np.cos(a) * r * 0.86, cy + np.sin(a) * r * 0.86
    p.part(p.cover(ellipse_polygon(gx, gy, r * 0.3, r * 0.3)), metal, dome=r * 0.2, specular=0.6)
    p.part(p.cover(ellipse_polygon(gx, gy, r * 0.22, r * 0.22)), gem, dome=r * 0.2, specular=0.9, shininess=60)
    return {"metal": as_list(metal), "gem": as_list(gem)}


def draw_key(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = axis_frame(cx, cy, ang)
    half = L / 2
    metal = (0.85, 0.7, 0.35) if rng.random() < 0.5 else (0.78, 0.79, 0.82)
    r = min(W / 2, half * 0.35)
    bow = np.clip(
        p.cover(ellipse_polygon(*at(-half + r, 0), r, r)) - p.cover(ellipse_polygon(*at(-half + r * 0.9, 0), r * 0.35, r * 0.35)), 0, 1
    )
    teeth = [at(-half + 2 * r, -r * 0.25), at(half, -r * 0.25), at(half, r * 0.2)]
    for k in range(4):
        u = half - (k + 0.5) * (half - r) * 0.3
        teeth += [at(u, r * 0.2), at(u - r * 0.1, r * 0.5), at(u - r * 0.3, r * 0.2)]
    teeth.append(at(-half + 2 * r, r * 0.2))
    cov = np.clip(bow + p.cover(np.array(teeth)), 0, 1)
    p.part(cov, metal, height=bevel_height(cov, 1.5, 1.5), specular=0.7)
    return {"metal": as_list(metal)}
