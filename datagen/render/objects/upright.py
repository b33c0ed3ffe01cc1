"""Pick objects standing up, seen from the front: bread, books, plants and flowers (pens and utensils
reuse their top-view drawing, turned upright). Each draws into a :class:`Patch` around its base."""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from datagen.render.draw import (
    as_list,
    bevel_height,
    capsule_polygon,
    ellipse_polygon,
    hsv,
    inner_distance,
    mix,
    rotate_points,
    rounded_rect_polygon,
    value_noise,
)
from datagen.render.objects.long import draw_pen, draw_utensil
from datagen.render.objects.patch import Patch, axis_frame

Axis = Callable[[float, float], tuple[float, float]]


def upright_bread(patch: Patch, rng: np.random.Generator, base_x: float, base_y: float, height: float, width: float,
                  lean_deg: float, up: Axis, kind: str) -> dict[str, Any]:
    toast = rng.uniform(0.0, 1.0)
    crumb = np.asarray(hsv(0.11, 0.25 + 0.35 * toast, 0.93 - 0.3 * toast))
    crust = np.asarray(hsv(0.07, 0.7, 0.55 - 0.2 * toast))
    hw, hh = width / 2, height
    body = rotate_points(
        np.array(
            [[base_x - hw, base_y + 2], [base_x + hw, base_y + 2], [base_x + hw, base_y - hh * 0.72], [base_x - hw, base_y - hh * 0.72]]
        ),
        base_x,
        base_y,
        lean_deg,
    )
    lobes = [
        rotate_points(ellipse_polygon(base_x + s * hw * 0.45, base_y - hh * 0.75, hw * 0.62, hh * 0.27), base_x, base_y, lean_deg)
        for s in (-1, 1)
    ]
    cov = np.clip(patch.cover(body) + patch.cover(lobes[0]) + patch.cover(lobes[1]), 0, 1)
    dist = inner_distance(cov)
    crust_w = max(1.5, width * 0.06)
    t = np.clip((dist - crust_w * 0.6) / (crust_w * 0.6), 0, 1)
    pores = value_noise(patch.rng, patch.shape, max(1.2, width * 0.03), 2)
    albedo = mix(tuple(crust), tuple(crumb), t) * (1.0 + 0.07 * pores[..., None] * t[..., None])
    patch.part(cov, np.clip(albedo, 0, 1), height=bevel_height(cov, crust_w * 1.5, crust_w), specular=0.02)
    return {"toast": round(float(toast), 3)}


def upright_book(patch: Patch, rng: np.random.Generator, base_x: float, base_y: float, height: float, width: float,
                 lean_deg: float, up: Axis, kind: str) -> dict[str, Any]:
    color = hsv(rng.uniform(0, 1), rng.uniform(0.3, 0.85), rng.uniform(0.25, 0.85))
    spine = patch.cover(rounded_rect_polygon(*up(height / 2, 0), height, width, width * 0.08, -90.0 + lean_deg))
    xx, yy = patch.grid()
    a = np.deg2rad(lean_deg)
    across = (xx - base_x) * np.cos(a) + (yy - base_y) * np.sin(a)
    curve = np.clip(1.0 - (across / (width / 2)) ** 2, 0, 1)
    patch.part(spine, color, height=np.sqrt(curve).astype(np.float32) * width * 0.3, specular=0.15)
    accent = (0.85, 0.72, 0.3) if rng.random() < 0.5 else (0.95, 0.95, 0.92)
    for u in rng.uniform(0.15, 0.85, size=int(rng.integers(1, 4))):
        band = patch.cover(rounded_rect_polygon(*up(height * u, 0), max(1.5, height * 0.03), width * 0.8, 0.5, -90.0 + lean_deg))
        patch.flat(band * spine, accent)
    pages = patch.cover(
        rounded_rect_polygon(*up(height - max(1.0, width * 0.06), 0), max(2.0, width * 0.12), width * 0.86, 0.5, -90.0 + lean_deg)
    )
    patch.flat(pages * spine, (0.95, 0.92, 0.84))
    return {"color": as_list(color)}


def upright_pen(patch: Patch, rng: np.random.Generator, base_x: float, base_y: float, height: float, width: float,
                lean_deg: float, up: Axis, kind: str) -> dict[str, Any]:
    return draw_pen(patch, *up(height / 2, 0), height, width, -90.0 + lean_deg, rng)


def upright_utensil(patch: Patch, rng: np.random.Generator, base_x: float, base_y: float, height: float, width: float,
                    lean_deg: float, up: Axis, kind: str) -> dict[str, Any]:
    return draw_utensil(patch, *up(height / 2, 0), height, width * 3.0, -90.0 + lean_deg, rng)


def _leaves(patch: Patch, rng: np.random.Generator, top: Axis, length: float, width: float, angle: float,
            stem_color: np.ndarray, base_x: float, base_y: float) -> None:
    for u in np.linspace(0.6, 1.0, 3):
        side = 1 if rng.random() < 0.5 else -1
        lx, ly = top(length * u, 0)
        leaf = rotate_points(ellipse_polygon(lx, ly, max(2.0, width * 0.45), max(1.2, width * 0.16)), lx, ly, angle + side * 50)
        leaf = leaf + np.array(top(0, side * width * 0.35)) - (base_x, base_y)
        patch.part(patch.cover(leaf), tuple(np.clip(stem_color * rng.uniform(0.9, 1.4), 0, 1)), dome=width * 0.08, specular=0.1)


def _blossom(patch: Patch, rng: np.random.Generator, top: Axis, length: float, width: float) -> list[float]:
    fx, fy = top(length, 0)
    petal = hsv(rng.uniform(0, 1), rng.uniform(0.4, 0.9), rng.uniform(0.7, 1.0))
    n_petals = int(rng.integers(5, 9))
    for j in range(n_petals):
        a = j * 360.0 / n_petals
        q = axis_frame(fx, fy, a)
        patch.part(
            patch.cover(ellipse_polygon(*q(max(1.5, width * 0.38), 0), max(1.5, width * 0.38), max(1.2, width * 0.17), a)),
            petal,
            dome=width * 0.1,
            specular=0.1,
        )
    patch.part(
        patch.cover(ellipse_polygon(fx, fy, max(1.2, width * 0.18), max(1.2, width * 0.18))),
        hsv(0.12, 0.8, 0.8),
        dome=width * 0.1,
        specular=0.1,
    )
    return as_list(petal)


def upright_stems(patch: Patch, rng: np.random.Generator, base_x: float, base_y: float, height: float, width: float,
                  lean_deg: float, up: Axis, kind: str) -> dict[str, Any]:
    """A plant (stems with leaves) or a flower (stems with a blossom each)."""
    params: dict[str, Any] = {}
    stem_color = np.asarray(hsv(rng.uniform(0.25, 0.35), rng.uniform(0.5, 0.8), rng.uniform(0.3, 0.55)))
    stems = int(rng.integers(3, 6)) if kind == "plant" else int(rng.integers(1, 4))
    for k in range(stems):
        spread = (k - (stems - 1) / 2) * (18.0 if kind == "plant" else 12.0) + rng.uniform(-6, 6)
        top = axis_frame(base_x, base_y, -90.0 + lean_deg + spread)
        length = height * rng.uniform(0.75, 1.0)
        patch.part(
            patch.cover(capsule_polygon(base_x, base_y, *top(length, 0), max(1.1, width * 0.05))),
            tuple(stem_color),
            dome=1.0,
            specular=0.05,
        )
        if kind == "plant":
            _leaves(patch, rng, top, length, width, -90.0 + lean_deg + spread, stem_color, base_x, base_y)
        else:
            params.setdefault("petals", []).append(_blossom(patch, rng, top, length, width))
    params.update({"stems": stems})
    return params
