"""Long objects drawn along their long axis: batteries, pens, tubes, utensils, tools, gloves."""
from __future__ import annotations

from typing import Any

import numpy as np

from datagen.render.draw import (
    as_list,
    bevel_height,
    capsule_polygon,
    dome_height,
    ellipse_polygon,
    hsv,
    rounded_rect_polygon,
)
from datagen.render.objects.patch import Patch, axis_frame, noise_tint


def draw_battery(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = axis_frame(cx, cy, ang)
    r = min(W / 2, L * 0.18)
    half = L / 2 - r * 0.2
    body = hsv(float(rng.choice([0.0, 0.6, 0.08, 0.3])), rng.uniform(0.0, 0.8), rng.uniform(0.15, 0.6))
    top = (0.85, 0.55, 0.2) if rng.random() < 0.5 else (0.75, 0.76, 0.78)
    p.part(p.cover(capsule_polygon(*at(-half * 0.92, 0), *at(half * 0.92, 0), r * 0.35)), (0.75, 0.75, 0.77), dome=r * 0.3, specular=0.5)
    p.part(p.cover(rounded_rect_polygon(*at(-half * 0.05, 0), 1.8 * half, 2 * r, r * 0.15, ang)), body, dome=r, specular=0.4)
    p.part(p.cover(rounded_rect_polygon(*at(half * 0.7, 0), 0.4 * half, 2 * r, r * 0.15, ang)), top, dome=r, specular=0.5)
    return {"body": as_list(body), "top": as_list(top)}


def draw_pen(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = axis_frame(cx, cy, ang)
    r = max(1.1, min(W / 2, L * 0.05))
    half = L / 2
    body = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.9), rng.uniform(0.15, 0.95))
    cap = hsv(rng.uniform(0, 1), rng.uniform(0.5, 0.9), rng.uniform(0.3, 0.9)) if rng.random() < 0.5 else body
    p.part(p.cover(capsule_polygon(*at(half * 0.72, 0), *at(half, 0), r * 0.7, r * 0.12)), (0.75, 0.75, 0.78), dome=r * 0.5, specular=0.5)
    p.part(p.cover(capsule_polygon(*at(-half * 0.95, 0), *at(half * 0.75, 0), r)), body, dome=r, specular=0.35)
    p.part(p.cover(capsule_polygon(*at(-half * 0.95, 0), *at(-half * 0.4, 0), r * 1.1)), cap, dome=r, specular=0.4)
    p.part(
        p.cover(capsule_polygon(*at(-half * 0.85, -r * 0.9), *at(-half * 0.45, -r * 0.9), r * 0.28)),
        (0.8, 0.8, 0.82),
        dome=r * 0.25,
        specular=0.6,
    )
    return {"body": as_list(body), "cap": as_list(cap)}


def draw_tube(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = axis_frame(cx, cy, ang)
    half, r = L / 2, W / 2
    color = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.7), rng.uniform(0.7, 0.98))
    body = np.array([at(-half * 0.92, -r), at(half * 0.55, -r * 0.6), at(half * 0.55, r * 0.6), at(-half * 0.92, r)])
    cov = p.cover(body)
    p.part(cov, color, dome=r * 0.7, specular=0.35)
    band = p.cover(np.array([at(-half * 0.3, -r * 0.85), at(0.1 * half, -r * 0.75), at(0.1 * half, r * 0.75), at(-half * 0.3, r * 0.85)]))
    p.flat(band * cov * 0.8, hsv(rng.uniform(0, 1), 0.8, 0.7))
    crimp = p.cover(rounded_rect_polygon(*at(-half * 0.94, 0), half * 0.12, 2 * r * 1.02, 1, ang))
    p.part(crimp, tuple(np.asarray(color) * 0.85), dome=1.5, specular=0.2)
    capc = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.8), rng.uniform(0.2, 0.95))
    p.part(p.cover(rounded_rect_polygon(*at(half * 0.75, 0), half * 0.42, r * 1.0, r * 0.2, ang)), capc, dome=r * 0.5, specular=0.4)
    return {"color": as_list(color), "cap": as_list(capc)}


def draw_utensil(
    p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, which: str | None = None
) -> dict[str, Any]:
    which = which or str(rng.choice(["spoon", "fork", "knife"]))
    at = axis_frame(cx, cy, ang)
    half = L / 2
    steel = (0.78, 0.79, 0.82)
    handle_color = steel if rng.random() < 0.6 else hsv(rng.uniform(0, 1), rng.uniform(0.3, 0.8), rng.uniform(0.2, 0.7))
    hw = max(1.1, min(W * 0.22, L * 0.045))
    p.part(
        p.cover(capsule_polygon(*at(-half, 0), *at(half * 0.15, 0), hw * 1.3, hw * 0.7)), handle_color, dome=hw, specular=0.6, shininess=40
    )
    if which == "spoon":
        bowl = p.cover(ellipse_polygon(*at(half * 0.55, 0), half * 0.45, min(W * 0.48, half * 0.3), ang))
        p.part(
            bowl, steel, height=-dome_height(bowl, half * 0.3, half * 0.15) + 2.0 * bevel_height(bowl, 1.5, 1.0), specular=0.7, shininess=40
        )
    elif which == "fork":
        head_w = min(W * 0.48, half * 0.22)
        p.part(p.cover(capsule_polygon(*at(half * 0.1, 0), *at(half * 0.45, 0), hw * 0.8, head_w)), steel, dome=2.0, specular=0.7)
        for k in range(4):
            v = (k - 1.5) / 1.5 * head_w * 0.78
            p.part(p.cover(capsule_polygon(*at(half * 0.42, v), *at(half, v), head_w * 0.13)), steel, dome=1.0, specular=0.7)
    else:
        blade = np.array(
            [at(half * 0.12, -hw * 1.1), at(half * 0.95, -hw * 1.4), at(half, 0), at(half * 0.9, hw * 1.6), at(half * 0.12, hw * 1.1)]
        )
        p.part(p.cover(blade), steel, height=bevel_height(p.cover(blade), 2.0, 1.0), specular=0.8, shininess=50)
    return {"utensil": which, "handle": as_list(handle_color)}


def draw_tool(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = axis_frame(cx, cy, ang)
    half = L / 2
    which = str(rng.choice(["screwdriver", "wrench"]))
    steel = (0.7, 0.71, 0.74)
    if which == "screwdriver":
        grip = hsv(float(rng.choice([0.0, 0.14, 0.6, 0.3])), rng.uniform(0.6, 0.9), rng.uniform(0.5, 0.85))
        r = min(W * 0.4, L * 0.09)
        p.part(p.cover(capsule_polygon(*at(-half * 0.1, 0), *at(half * 0.95, 0), r * 0.25, r * 0.18)), steel, dome=r * 0.2, specular=0.7)
        p.part(p.cover(capsule_polygon(*at(-half * 0.95, 0), *at(-half * 0.1, 0), r, r * 0.8)), grip, dome=r, specular=0.4)
        return {"tool": which, "grip": as_list(grip)}
    r = min(W * 0.45, L * 0.12)
    p.part(p.cover(capsule_polygon(*at(-half * 0.8, 0), *at(half * 0.8, 0), r * 0.35)), steel, dome=r * 0.3, specular=0.7)
    for end in (-1, 1):
        head = np.clip(
            p.cover(ellipse_polygon(*at(end * half * 0.8, 0), r, r))
            - p.cover(rounded_rect_polygon(*at(end * half, 0), r * 1.4, r * 0.8, r * 0.1, ang)),
            0,
            1,
        )
        p.part(head, steel, height=bevel_height(head, 2.0, 1.5), specular=0.7)
    return {"tool": which}


def draw_glove(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = axis_frame(cx, cy, ang)
    color = hsv(rng.uniform(0, 1), rng.uniform(0.2, 0.8), rng.uniform(0.3, 0.9))
    half, hw = L / 2, W / 2
    parts = [rounded_rect_polygon(*at(-half * 0.25, 0), half * 1.3, hw * 1.6, hw * 0.4, ang)]
    for k in range(4):
        v = (k - 1.5) / 1.5 * hw * 0.6
        length = half * (0.55 - 0.1 * abs(k - 1.5) / 1.5)
        parts.append(capsule_polygon(*at(half * 0.3, v), *at(half * 0.3 + length, v), hw * 0.18))
    parts.append(capsule_polygon(*at(-half * 0.1, hw * 0.7), *at(half * 0.25, hw * 1.0), hw * 0.18))
    cov = np.clip(sum(p.cover(q) for q in parts), 0, 1)
    p.part(cov, noise_tint(p, color, 0.08, 1.5), dome=hw * 0.4, specular=0.05)
    return {"color": as_list(color)}
