"""Food and produce seen from above: eggs, fruit, peppers, muffins, ice cubes, chocolate, broccoli."""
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
    jitter_color,
    rounded_rect_polygon,
    value_noise,
)
from datagen.render.objects.patch import Patch, axis_frame, noise_tint

FRUITS: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    # name: hue range, saturation range, value range
    "red apple": ((0.98, 1.02), (0.7, 0.9), (0.55, 0.8)),
    "green apple": ((0.2, 0.27), (0.55, 0.8), (0.6, 0.85)),
    "orange": ((0.06, 0.09), (0.85, 1.0), (0.85, 1.0)),
    "lemon": ((0.13, 0.16), (0.75, 0.95), (0.85, 1.0)),
    "plum": ((0.8, 0.9), (0.5, 0.7), (0.3, 0.5)),
    "peach": ((0.03, 0.07), (0.45, 0.7), (0.85, 1.0)),
    "tangerine": ((0.055, 0.08), (0.9, 1.0), (0.9, 1.0)),
}


def pick_color(rng: np.random.Generator, spec: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]) -> Color:
    (h0, h1), (s0, s1), (v0, v1) = spec
    return hsv(rng.uniform(h0, h1), rng.uniform(s0, s1), rng.uniform(v0, v1))


def draw_egg(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    brown = bool(rng.random() < 0.5)
    color = (
        hsv(rng.uniform(0.06, 0.09), rng.uniform(0.35, 0.55), rng.uniform(0.7, 0.88))
        if brown
        else hsv(0.1, rng.uniform(0.03, 0.1), rng.uniform(0.9, 0.98))
    )
    r = min(L, W) / 2
    rx, ry = r * rng.uniform(1.0, 1.12), r * rng.uniform(0.88, 1.0)
    cov = p.cover(ellipse_polygon(cx, cy, rx, ry, ang))
    p.part(cov, noise_tint(p, color, 0.04, 3.0), height=p.ellipse_height(cx, cy, rx, ry, ang, r), specular=0.15, shininess=14)
    return {"color": as_list(color), "brown": brown}


def draw_fruit(
    p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, variety: str | None = None
) -> dict[str, Any]:
    variety = variety or str(rng.choice(["red apple", "green apple", "orange", "lemon", "plum", "peach"]))
    color = pick_color(rng, FRUITS[variety])
    r = min(L, W) / 2
    aspect = 1.25 if variety == "lemon" else rng.uniform(1.0, 1.08)
    cov = p.cover(ellipse_polygon(cx, cy, r, r / aspect, ang))
    fruit_height = p.ellipse_height(cx, cy, r, r / aspect, ang, r)
    pitted = variety in ("orange", "tangerine", "lemon")
    albedo = noise_tint(p, color, 0.08 if pitted else 0.05, 1.5 if pitted else 5.0)
    if variety in ("red apple", "peach"):
        # apples and peaches are blushed towards a yellow-green / yellow on one side
        xx, yy = p.grid()
        t = np.clip(0.5 + 0.5 * ((xx - cx) * np.cos(ang) + (yy - cy) * np.sin(ang)) / r, 0, 1) ** 2
        albedo = albedo * (1 - 0.5 * t[..., None]) + np.asarray(hsv(0.13, 0.6, 0.95), np.float32) * 0.5 * t[..., None]
    p.part(cov, albedo, height=fruit_height, specular=0.3 if variety != "peach" else 0.05, shininess=25)
    if variety == "peach":
        crease = p.cover(capsule_polygon(cx - 0.7 * r * np.cos(np.deg2rad(ang)), cy - 0.7 * r * np.sin(np.deg2rad(ang)), cx, cy, r * 0.04))
        p.flat(crease * 0.5, tuple(np.asarray(color) * 0.6))
    if variety in ("red apple", "green apple", "plum", "peach"):
        p.part(p.cover(ellipse_polygon(cx, cy, r * 0.12, r * 0.12)), tuple(np.asarray(color) * 0.45), dome=r * 0.1, specular=0.0)
        p.part(p.cover(capsule_polygon(cx, cy, cx + r * 0.25, cy - r * 0.2, r * 0.04)), (0.35, 0.22, 0.1), dome=2, specular=0.0)
    elif variety in ("orange", "tangerine", "lemon"):
        p.part(p.cover(ellipse_polygon(cx, cy, r * 0.06, r * 0.06)), (0.4, 0.45, 0.15), dome=1.5, specular=0.0)
    return {"variety": variety, "color": as_list(color)}


def draw_pepper(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    color = hsv(float(rng.choice([0.0, 0.11, 0.28])) + rng.uniform(-0.01, 0.01), rng.uniform(0.8, 0.95), rng.uniform(0.6, 0.9))
    r = min(L, W) / 2
    lobes = [
        ellipse_polygon(cx + 0.38 * r * np.cos(a), cy + 0.38 * r * np.sin(a), 0.6 * r, 0.6 * r)
        for a in np.deg2rad(ang + np.arange(4) * 90 + 45)
    ]
    cov = np.clip(sum(p.cover(lobe) for lobe in lobes), 0, 1)
    p.part(cov, color, dome=r * 0.6, specular=0.5, shininess=40)
    p.part(p.cover(ellipse_polygon(cx, cy, r * 0.18, r * 0.18)), (0.25, 0.45, 0.15), dome=r * 0.15, specular=0.1)
    return {"color": as_list(color)}


def draw_muffin(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2
    paper = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.6), rng.uniform(0.75, 0.98))
    xx, yy = p.grid()
    ridges = 0.85 + 0.15 * np.sin(np.arctan2(yy - cy, xx - cx) * int(rng.integers(18, 30)))
    cup = p.cover(ellipse_polygon(cx, cy, r, r))
    p.part(cup, np.asarray(paper, np.float32) * ridges[..., None], height=bevel_height(cup, r * 0.15, r * 0.15), specular=0.05)
    crumb = hsv(rng.uniform(0.05, 0.09), rng.uniform(0.5, 0.8), rng.uniform(0.35, 0.75))
    tx, ty = cx + rng.uniform(-1, 1), cy + rng.uniform(-1, 1)
    top = p.cover(ellipse_polygon(tx, ty, r * 0.86, r * 0.84, ang))
    albedo = noise_tint(p, crumb, 0.18, max(1.5, r * 0.12))
    chips = (value_noise(p.rng, p.shape, max(1.5, r * 0.1), 1) > 1.0).astype(np.float32)
    chip_color = np.asarray((0.25, 0.13, 0.07) if rng.random() < 0.6 else (0.2, 0.2, 0.45), np.float32)
    albedo = albedo * (1 - chips[..., None]) + chip_color * chips[..., None]
    height = p.ellipse_height(tx, ty, r * 0.86, r * 0.84, ang, r * 0.6) + 0.8 * r * 0.08 * value_noise(
        p.rng, p.shape, max(1.5, r * 0.15), 2
    )
    p.part(top, albedo, height=height, specular=0.04, shininess=8)
    return {"paper": as_list(paper), "crumb": as_list(crumb)}


def draw_ice_cube(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    color = hsv(rng.uniform(0.5, 0.58), rng.uniform(0.04, 0.15), rng.uniform(0.88, 0.98))
    s = min(L, W)
    cov = p.cover(rounded_rect_polygon(cx, cy, s, s * rng.uniform(0.9, 1.0), s * 0.18, ang))
    cloud = value_noise(p.rng, p.shape, max(2.0, s * 0.2), 2)
    p.part(
        cov,
        np.clip(np.asarray(color, np.float32) * (0.93 + 0.06 * cloud[..., None]), 0, 1),
        height=bevel_height(cov, s * 0.3, s * 0.3),
        specular=0.7,
        shininess=50,
    )
    return {"color": as_list(color)}


def draw_chocolate(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    color = hsv(rng.uniform(0.04, 0.07), rng.uniform(0.5, 0.8), rng.uniform(0.18, 0.45))
    s = min(L, W)
    round_ = bool(rng.random() < 0.4)
    cov = p.cover(ellipse_polygon(cx, cy, s / 2, s / 2) if round_ else rounded_rect_polygon(cx, cy, s, s, s * 0.15, ang))
    p.part(cov, color, height=bevel_height(cov, s * 0.25, s * 0.2), specular=0.25, shininess=30)
    drizzle = p.cover(capsule_polygon(cx - s * 0.3, cy - s * 0.1, cx + s * 0.3, cy + s * 0.1, max(0.8, s * 0.04)))
    p.part(drizzle, jitter_color(rng, (0.85, 0.75, 0.6), 0.1), dome=1.0, specular=0.2)
    return {"color": as_list(color), "round": round_}


def draw_food(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    which = str(rng.choice(["fruit", "muffin", "cookie", "sandwich", "broccoli", "egg"]))
    if which == "fruit":
        return {"food": which, **draw_fruit(p, cx, cy, L, W, ang, rng)}
    if which == "muffin":
        return {"food": which, **draw_muffin(p, cx, cy, L, W, ang, rng)}
    if which == "egg":
        return {"food": which, **draw_egg(p, cx, cy, L, W, ang, rng)}
    r = min(L, W) / 2
    if which == "cookie":
        color = hsv(rng.uniform(0.07, 0.1), rng.uniform(0.5, 0.7), rng.uniform(0.6, 0.8))
        cov = p.cover(ellipse_polygon(cx, cy, r, r * rng.uniform(0.92, 1.0), ang))
        albedo = noise_tint(p, color, 0.12, 2.0)
        chips = (value_noise(p.rng, p.shape, max(1.5, r * 0.12), 1) > 1.1).astype(np.float32)
        albedo = albedo * (1 - chips[..., None]) + np.float32(0.2) * chips[..., None]
        p.part(cov, albedo, height=bevel_height(cov, r * 0.3, r * 0.15), specular=0.03)
        return {"food": which, "color": as_list(color)}
    if which == "sandwich":
        at = axis_frame(cx, cy, ang)
        tri = np.array([at(-r, -r * 0.9), at(r, -r * 0.9), at(-r, r * 0.95)])
        crust = hsv(0.08, 0.6, 0.65)
        c = p.cover(tri)
        p.part(c, crust, height=bevel_height(c, r * 0.2, r * 0.2), specular=0.02)
        inner = p.cover(np.array([at(-r * 0.82, -r * 0.75), at(r * 0.55, -r * 0.75), at(-r * 0.82, r * 0.55)]))
        p.part(inner, noise_tint(p, (0.95, 0.88, 0.7), 0.08, 1.5), height=bevel_height(inner, r * 0.2, r * 0.1) + 2.0, specular=0.02)
        return {"food": which}
    green = hsv(rng.uniform(0.25, 0.33), rng.uniform(0.6, 0.8), rng.uniform(0.35, 0.6))
    for k in range(7):
        a = k * 2 * np.pi / 7 + rng.uniform(-0.2, 0.2)
        rr = r * (0.55 if k else 0.0)
        c = p.cover(ellipse_polygon(cx + rr * np.cos(a), cy + rr * np.sin(a), r * 0.42, r * 0.42))
        p.part(c, noise_tint(p, green, 0.2, 1.2), dome=r * 0.4, specular=0.05)
    return {"food": "broccoli", "color": as_list(green)}
