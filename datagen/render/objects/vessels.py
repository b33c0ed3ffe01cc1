"""Standing vessels and cylinders seen from above (their side shows when seen obliquely):
bottles, cans, cups, mugs, glasses, candles, pegs, lipsticks."""
from __future__ import annotations

from typing import Any

import numpy as np

from datagen.render.draw import (
    Color,
    as_list,
    bevel_height,
    capsule_polygon,
    dome_height,
    ellipse_polygon,
    hsv,
    rounded_rect_polygon,
)
from datagen.render.objects.patch import Patch, noise_tint
from datagen.render.objects.small import draw_disc, draw_ring


def draw_bottle(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    glass = hsv(float(rng.choice([0.3, 0.08, 0.55, 0.0])), rng.uniform(0.2, 0.7), rng.uniform(0.35, 0.85))
    cap = hsv(rng.uniform(0, 1), rng.uniform(0.4, 0.9), rng.uniform(0.5, 0.95))
    r = min(L, W) / 2
    body = p.cover(ellipse_polygon(cx, cy, r, r))
    p.part(body, glass, height=p.ellipse_height(cx, cy, r, r, 0.0, r), specular=0.6, shininess=45)
    p.part(draw_ring(p, cx, cy, r * 0.5, r * 0.4), tuple(np.asarray(glass) * 0.8), dome=r * 0.05, specular=0.3)
    draw_disc(p, cx, cy, r * 0.36, cap, r * 0.08, 0.3)
    return {"glass": as_list(glass), "cap": as_list(cap)}


def draw_can(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2
    band = hsv(rng.uniform(0, 1), rng.uniform(0.6, 1.0), rng.uniform(0.5, 0.9))
    draw_side(p, cx, cy, r, r, band, 0.45)
    p.part(p.cover(ellipse_polygon(cx, cy, r, r)), band, dome=r * 0.25, specular=0.4)
    metal = (0.78, 0.79, 0.8)
    draw_disc(p, cx, cy, r * 0.9, metal, r * 0.1, 0.5)
    p.part(
        p.cover(ellipse_polygon(cx, cy, r * 0.78, r * 0.78)),
        tuple(np.asarray(metal) * 0.9),
        height=-bevel_height(p.cover(ellipse_polygon(cx, cy, r * 0.78, r * 0.78)), 2, 2),
        specular=0.4,
    )
    a = np.deg2rad(ang)
    tx, ty = cx + np.cos(a) * r * 0.35, cy + np.sin(a) * r * 0.35
    p.part(p.cover(rounded_rect_polygon(tx, ty, r * 0.5, r * 0.28, r * 0.1, ang)), (0.7, 0.71, 0.72), dome=1.5, specular=0.5)
    return {"band": as_list(band)}


def draw_side(p: Patch, cx: float, cy: float, r_top: float, r_bottom: float, color: Color, specular: float = 0.3) -> None:
    """The visible side of a standing cylinder whose top (centre cx, cy) is ``p.rise`` px above its
    base: a (tapered) band shaded across its width, closed by the bottom circle."""
    rise = p.rise
    if rise <= 0.5:
        return
    side = np.array([[cx - r_top, cy], [cx + r_top, cy], [cx + r_bottom, cy + rise], [cx - r_bottom, cy + rise]])
    cov = np.clip(p.cover(side) + p.cover(ellipse_polygon(cx, cy + rise, r_bottom, r_bottom)), 0, 1)
    xx, yy = p.grid()
    local_r = r_top + (r_bottom - r_top) * np.clip((yy - cy) / rise, 0, 1)
    across = (xx - cx) / np.maximum(local_r, 1.0)
    height = (np.sqrt(np.clip(1 - across ** 2, 0, 1)) * local_r).astype(np.float32)
    p.part(cov, color, height=height, specular=specular, shininess=30)


def draw_cup_like(
    p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, kind: str, style: str | None = None
) -> dict[str, Any]:
    r = min(L, W) / 2
    if kind == "mug" or (kind == "cup" and style != "takeaway"):
        has_handle = True
        body = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.7), rng.uniform(0.5, 0.97))
        r_body = r * (0.78 if kind == "mug" else 0.82)
        draw_side(p, cx, cy, r_body, r_body * (0.97 if kind == "mug" else 0.7), body, 0.35)
        a = np.deg2rad(ang)
        # the handle sits on the side, half-way down
        hx, hy = cx + np.cos(a) * r_body * 1.02, cy + np.sin(a) * r_body * 1.02 + p.rise * 0.45
        h_out = r_body * (0.42 if kind == "mug" else 0.3)
        handle = np.clip(
            p.cover(ellipse_polygon(hx, hy, h_out, h_out * 0.8, ang)) - p.cover(ellipse_polygon(hx, hy, h_out * 0.55, h_out * 0.4, ang)),
            0,
            1,
        )
        p.part(handle, body, dome=h_out * 0.25, specular=0.35, shininess=40)
        rim = p.cover(ellipse_polygon(cx, cy, r_body, r_body))
        p.part(rim, body, dome=r_body * 0.12, specular=0.35, shininess=40)
        liquid = str(rng.choice(["coffee", "tea", "milk", "empty"]))
        inner_r = r_body * (0.86 if kind == "mug" else 0.88)
        inner = p.cover(ellipse_polygon(cx, cy, inner_r, inner_r))
        lc = {"coffee": (0.3, 0.18, 0.1), "tea": (0.55, 0.3, 0.1), "milk": (0.95, 0.93, 0.88), "empty": tuple(np.asarray(body) * 0.85)}[
            liquid
        ]
        if liquid == "empty":
            p.part(inner, lc, height=-dome_height(inner, inner_r, inner_r * 0.8), specular=0.2)
        else:
            p.part(inner, lc, height=np.zeros(p.shape, np.float32), specular=0.0)
            # a soft rim shadow on the liquid surface
            p.flat(
                np.clip(inner - p.cover(ellipse_polygon(cx + r * 0.05, cy + r * 0.05, inner_r * 0.9, inner_r * 0.9)), 0, 1) * 0.35,
                (0, 0, 0),
            )
        return {"style": "ceramic", "body": as_list(body), "liquid": liquid, "handle_deg": round(float(ang), 2), "handle": has_handle}
    if kind == "cup":  # takeaway cup with a lid
        lid = hsv(0.0, 0.0, float(rng.choice([0.95, 0.15])) + rng.uniform(-0.03, 0.03))
        sleeve = hsv(rng.uniform(0.05, 0.1), rng.uniform(0.3, 0.6), rng.uniform(0.5, 0.8))
        draw_side(p, cx, cy, r, r * 0.75, sleeve, 0.05)
        p.part(p.cover(ellipse_polygon(cx, cy, r, r)), sleeve, dome=r * 0.1, specular=0.05)
        lid_cov = p.cover(ellipse_polygon(cx, cy, r * 0.9, r * 0.9))
        p.part(lid_cov, lid, height=bevel_height(lid_cov, r * 0.2, r * 0.1), specular=0.35)
        p.part(draw_ring(p, cx, cy, r * 0.62, r * 0.52), tuple(np.asarray(lid) * 0.9), dome=r * 0.05, specular=0.3)
        a = np.deg2rad(ang)
        p.flat(
            p.cover(rounded_rect_polygon(cx + np.cos(a) * r * 0.72, cy + np.sin(a) * r * 0.72, r * 0.3, r * 0.09, r * 0.04, ang + 90)),
            (0.1, 0.08, 0.07),
        )
        return {"style": "takeaway", "lid": as_list(lid), "sleeve": as_list(sleeve)}
    # glass: thin rim, pale interior with a bright highlight arc
    tint = hsv(rng.uniform(0.45, 0.6), rng.uniform(0.03, 0.15), rng.uniform(0.8, 0.95))
    draw_side(p, cx, cy, r * 0.9, r * 0.8, tuple(np.asarray(tint) * 0.95), 0.35)
    rim = p.cover(ellipse_polygon(cx, cy, r * 0.9, r * 0.9))
    p.part(rim, tint, dome=r * 0.08, specular=0.8, shininess=60)
    inner = p.cover(ellipse_polygon(cx, cy, r * 0.82, r * 0.82))
    p.part(inner, tuple(np.asarray(tint) * 0.92), height=-dome_height(inner, r * 0.8, r * 0.3), specular=0.6, shininess=50)
    p.flat(np.clip(draw_ring(p, cx - r * 0.1, cy - r * 0.1, r * 0.6, r * 0.52), 0, 1) * 0.5, (1.0, 1.0, 1.0))
    return {"style": "glass", "tint": as_list(tint)}


def draw_candle(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2
    draw_disc(p, cx, cy, r, (0.8, 0.8, 0.82), r * 0.1, 0.6)
    wax = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.4), rng.uniform(0.85, 1.0))
    wc = p.cover(ellipse_polygon(cx, cy, r * 0.86, r * 0.86))
    p.part(wc, wax, height=-bevel_height(wc, r * 0.1, r * 0.05), specular=0.1)
    p.part(p.cover(capsule_polygon(cx, cy, cx + r * 0.08, cy + r * 0.05, max(0.8, r * 0.05))), (0.1, 0.1, 0.1), dome=1.0, specular=0.0)
    return {"wax": as_list(wax)}


def draw_cylinder(
    p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, wood: bool = False
) -> dict[str, Any]:
    r = min(L, W) / 2
    color = (
        hsv(rng.uniform(0.07, 0.1), rng.uniform(0.35, 0.55), rng.uniform(0.6, 0.85))
        if wood or rng.random() < 0.4
        else hsv(rng.uniform(0, 1), rng.uniform(0.5, 0.9), rng.uniform(0.55, 0.9))
    )
    cov = p.cover(ellipse_polygon(cx, cy, r, r))
    albedo = noise_tint(p, color, 0.06, 2.0)
    # concentric growth rings on the end grain of wooden pegs
    if wood:
        xx, yy = p.grid()
        rings = 0.5 + 0.5 * np.sin(np.hypot(xx - cx, yy - cy) * (2 * np.pi / max(2.0, r * 0.25)))
        albedo = albedo * (0.92 + 0.08 * rings[..., None])
    p.part(cov, albedo, height=bevel_height(cov, r * 0.25, r * 0.2), specular=0.15)
    return {"color": as_list(color), "wood": wood}


def draw_lipstick(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2
    tube = (0.82, 0.68, 0.3) if rng.random() < 0.5 else (0.12, 0.12, 0.13)
    draw_disc(p, cx, cy, r, tube, r * 0.2, 0.6)
    stick = hsv(rng.uniform(0.93, 1.02), rng.uniform(0.6, 0.9), rng.uniform(0.5, 0.9))
    sc = p.cover(ellipse_polygon(cx, cy, r * 0.62, r * 0.62))
    p.part(sc, stick, height=dome_height(sc, r * 0.6, r * 0.6) + np.float32(0), specular=0.5)
    return {"tube": as_list(tube), "stick": as_list(stick)}
