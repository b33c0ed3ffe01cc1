"""Boxy flat objects seen from above: cards, notepads, blocks, toy cars, wood, boxes."""
from __future__ import annotations

from typing import Any

import numpy as np

from datagen.render.draw import (
    as_list,
    bevel_height,
    ellipse_polygon,
    hsv,
    rounded_rect_polygon,
)
from datagen.render.objects.patch import Patch, axis_frame


def draw_flat_box(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, kind: str) -> dict[str, Any]:
    at = axis_frame(cx, cy, ang)
    params: dict[str, Any] = {}
    if kind == "cards":
        back = hsv(float(rng.choice([0.0, 0.6])), 0.7, 0.6)
        for k in range(3, 0, -1):
            c = p.cover(rounded_rect_polygon(*at(k * 1.0, k * 0.8), L, W, min(L, W) * 0.08, ang))
            p.part(c, (0.95, 0.95, 0.93), height=bevel_height(c, 1.0, 0.5), specular=0.1)
        c = p.cover(rounded_rect_polygon(cx, cy, L, W, min(L, W) * 0.08, ang))
        p.part(c, (0.98, 0.98, 0.97), height=bevel_height(c, 1.0, 0.5), specular=0.15)
        inner = p.cover(rounded_rect_polygon(cx, cy, L * 0.82, W * 0.8, min(L, W) * 0.06, ang))
        p.flat(inner, back)
        p.flat(p.cover(rounded_rect_polygon(cx, cy, L * 0.3, W * 0.3, min(L, W) * 0.1, ang + 45)), (0.97, 0.95, 0.9))
        return {"back": as_list(back)}
    if kind == "notepad":
        paper = hsv(float(rng.choice([0.15, 0.0])), float(rng.choice([0.45, 0.0])), 0.97)
        c = p.cover(rounded_rect_polygon(cx, cy, L, W, 2, ang))
        p.part(c, paper, height=bevel_height(c, 1.5, 1.0), specular=0.05)
        xx, yy = p.grid()
        a = np.deg2rad(ang)
        across = -np.sin(a) * (xx - cx) + np.cos(a) * (yy - cy)
        lines = (np.abs(((across / max(3.0, W * 0.1)) % 1.0) - 0.5) > 0.45).astype(np.float32)
        inner = p.cover(rounded_rect_polygon(*at(L * 0.05, 0), L * 0.8, W * 0.85, 1, ang))
        p.flat(lines * inner * 0.6, (0.45, 0.6, 0.85))
        for k in range(max(3, int(W / 6))):
            v = (k + 0.5) / max(3, int(W / 6)) * W - W / 2
            p.part(p.cover(ellipse_polygon(*at(-L / 2 + 3, v), 1.6, 1.6)), (0.2, 0.2, 0.22), dome=1.0, specular=0.5)
        return {"paper": as_list(paper)}
    if kind == "block":
        color = hsv(float(rng.choice([0.0, 0.08, 0.15, 0.33, 0.6, 0.75])), rng.uniform(0.7, 0.95), rng.uniform(0.65, 0.95))
        s = min(L, W)
        studs = int(rng.integers(1, 3))
        c = p.cover(rounded_rect_polygon(cx, cy, s * (1.0 if studs == 2 else 0.9), s * (1.0 if studs == 2 else 0.9), s * 0.06, ang))
        p.part(c, color, height=bevel_height(c, s * 0.08, s * 0.08), specular=0.4)
        step = s * 0.25 if studs == 2 else 0.0
        for du in ((-step, step) if studs == 2 else (0.0,)):
            for dv in ((-step, step) if studs == 2 else (0.0,)):
                sc = p.cover(ellipse_polygon(*at(du, dv), s * 0.14, s * 0.14))
                p.part(sc, color, height=bevel_height(sc, s * 0.05, s * 0.05) + 3.0, specular=0.5)
        return {"color": as_list(color), "studs": studs}
    if kind == "toy_car":
        color = hsv(rng.uniform(0, 1), rng.uniform(0.6, 0.95), rng.uniform(0.55, 0.95))
        for su in (-0.3, 0.3):
            for sv in (-1, 1):
                p.part(
                    p.cover(rounded_rect_polygon(*at(su * L, sv * W * 0.42), L * 0.22, W * 0.22, W * 0.06, ang)),
                    (0.1, 0.1, 0.1),
                    dome=W * 0.08,
                    specular=0.2,
                )
        c = p.cover(rounded_rect_polygon(cx, cy, L * 0.98, W * 0.75, W * 0.25, ang))
        p.part(c, color, height=bevel_height(c, W * 0.2, W * 0.2), specular=0.6, shininess=40)
        p.part(
            p.cover(rounded_rect_polygon(*at(-L * 0.05, 0), L * 0.42, W * 0.55, W * 0.15, ang)),
            (0.2, 0.28, 0.35),
            dome=W * 0.15,
            specular=0.7,
        )
        p.part(p.cover(rounded_rect_polygon(*at(-L * 0.05, 0), L * 0.25, W * 0.5, W * 0.1, ang)), color, dome=W * 0.1, specular=0.5)
        return {"color": as_list(color)}
    if kind == "wood":
        from datagen.render.draw import wood_texture

        base = np.asarray(hsv(rng.uniform(0.06, 0.1), rng.uniform(0.35, 0.6), rng.uniform(0.55, 0.85)))
        c = p.cover(rounded_rect_polygon(cx, cy, L, W, 1.5, ang))
        tex = wood_texture(p.rng, p.shape, tuple(base * 0.75), tuple(np.minimum(base * 1.1, 1)), ang, max(2.5, W * 0.15))
        p.part(c, tex, height=bevel_height(c, 2.0, 2.0), specular=0.05)
        return {"color": as_list(tuple(base))}
    # box
    color = hsv(rng.uniform(0, 1), rng.uniform(0.2, 0.8), rng.uniform(0.5, 0.95))
    c = p.cover(rounded_rect_polygon(cx, cy, L, W, 1.5, ang))
    p.part(c, color, height=bevel_height(c, 2.5, 2.5), specular=0.15)
    p.flat(p.cover(rounded_rect_polygon(cx, cy, L * 0.96, max(1.0, W * 0.05), 0, ang)) * 0.5, tuple(np.asarray(color) * 0.6))
    label = hsv(rng.uniform(0, 1), 0.3, 0.95)
    p.flat(p.cover(rounded_rect_polygon(*at(L * 0.2, W * 0.2), L * 0.3, W * 0.25, 1.0, ang)) * 0.9, label)
    params.update({"color": as_list(color), "label": as_list(label)})
    return params
