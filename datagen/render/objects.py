"""Pick objects of the procedural renderer, drawn as shaded sprites.

``draw_top(kind, ...)`` draws an object seen from above (eggs in a carton, mugs on coasters,
utensils in an organizer); ``draw_upright(kind, ...)`` draws an object standing up, seen from the
front (bread in a toaster, books in a holder, pens in a cup). Each returns the sprite, the object's
height above its support in px (for the cast shadow) and its JSON-able parameters.
"""
from __future__ import annotations

from typing import Any, Callable

import cv2
import numpy as np

from datagen.render.draw import (
    Color,
    Light,
    apply_shading,
    as_list,
    bevel_height,
    capsule_polygon,
    dome_height,
    ellipse_polygon,
    hsv,
    jitter_color,
    mix,
    poly_coverage,
    rotate_points,
    rounded_rect_polygon,
    shade,
    value_noise,
)
from datagen.render.scene import Sprite

TOP_KINDS = (
    "egg", "fruit", "tangerine", "peach", "pepper", "muffin", "bead", "coin", "pill", "capsule", "ice_cube",
    "chocolate", "bottle", "can", "cup", "mug", "glass", "candle", "cylinder", "peg", "lipstick", "jewelry",
    "battery", "pen", "tube", "utensil", "tool", "glove", "key", "cards", "notepad", "block", "toy_car",
    "wood", "box", "food",
)
UPRIGHT_KINDS = ("bread", "book", "pen", "utensil", "plant", "flower")
SIDE_KINDS = ("cup", "mug", "glass", "can")  # drawn with their side showing when seen obliquely (``rise``)
LONG_KINDS = ("battery", "pen", "tube", "utensil", "tool", "glove", "lipstick")  # drawn along the long axis


class Patch:
    """A local RGBA patch around (cx, cy) with half-size ``radius`` px; parts are shaded and
    composited in order. Points passed to the part methods are in scene coordinates."""

    def __init__(self, cx: float, cy: float, rx: float, ry: float, light: Light, rng: np.random.Generator) -> None:
        self.x0, self.y0 = int(np.floor(cx - rx - 3)), int(np.floor(cy - ry - 3))
        self.w, self.h = int(np.ceil(2 * rx + 6)), int(np.ceil(2 * ry + 6))
        self.color = np.zeros((self.h, self.w, 3), np.float32)
        self.alpha = np.zeros((self.h, self.w), np.float32)
        self.light, self.rng = light, rng
        self.rise = 0.0  # px the top of a standing object appears above its base (oblique view)

    @property
    def shape(self) -> tuple[int, int]:
        return self.h, self.w

    def cover(self, *polygons: np.ndarray) -> np.ndarray:
        return poly_coverage(self.shape, [np.asarray(p) - (self.x0, self.y0) for p in polygons])

    def grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Scene coordinates (x, y) of every patch pixel centre."""
        yy, xx = np.mgrid[0:self.h, 0:self.w].astype(np.float32)
        return xx + self.x0, yy + self.y0

    def _box(self, coverage: np.ndarray, pad: int = 2) -> tuple[slice, slice] | None:
        """Bounding rows/cols of a coverage map (padded): parts are shaded only there (speed)."""
        x, y, w, h = cv2.boundingRect((coverage > 0).astype(np.uint8))
        if w == 0 or h == 0:
            return None
        return slice(max(0, y - pad), min(self.h, y + h + pad)), slice(max(0, x - pad), min(self.w, x + w + pad))

    def part(
        self,
        coverage: np.ndarray,
        albedo: Color | np.ndarray,
        height: np.ndarray | None = None,
        specular: float = 0.1,
        shininess: float = 20.0,
        dome: float | None = None,
    ) -> None:
        """Shade ``albedo`` with ``height`` (or a dome of radius ``dome`` px) and composite it."""
        box = self._box(coverage)
        if box is None:
            return
        cov = coverage[box]
        if height is None:
            radius = dome if dome is not None else 3.0
            hmap = dome_height(cov, abs(radius), radius)
        else:
            hmap = np.broadcast_to(np.asarray(height, np.float32), self.shape)[box]
        factor, spec = shade(hmap, self.light, specular, shininess)
        alb = np.asarray(albedo, np.float32)
        base = alb[box] if alb.ndim == 3 else np.broadcast_to(alb, cov.shape + (3,))
        rgb = apply_shading(base, factor, spec)
        keep = 1.0 - cov
        self.color[box] = rgb * cov[..., None] + self.color[box] * keep[..., None]
        self.alpha[box] = cov + self.alpha[box] * keep

    def flat(self, coverage: np.ndarray, albedo: Color | np.ndarray) -> None:
        """Composite an unshaded decal (print, label, liquid surface)."""
        box = self._box(coverage)
        if box is None:
            return
        cov = coverage[box]
        alb = np.asarray(albedo, np.float32)
        base = alb[box] if alb.ndim == 3 else np.broadcast_to(alb, cov.shape + (3,))
        keep = 1.0 - cov
        self.color[box] = base * cov[..., None] + self.color[box] * keep[..., None]
        self.alpha[box] = cov + self.alpha[box] * keep

    def ellipse_height(self, cx: float, cy: float, rx: float, ry: float, angle_deg: float, height: float) -> np.ndarray:
        """Analytic ellipsoid height (h, w): smooth normals for eggs, fruit, beads (no facets)."""
        xx, yy = self.grid()
        a = np.deg2rad(angle_deg)
        u = (np.cos(a) * (xx - cx) + np.sin(a) * (yy - cy)) / max(rx, 1e-3)
        v = (-np.sin(a) * (xx - cx) + np.cos(a) * (yy - cy)) / max(ry, 1e-3)
        return (height * np.sqrt(np.clip(1.0 - u * u - v * v, 0.0, 1.0))).astype(np.float32)

    def sprite(self) -> Sprite:
        # straight colour: the parts were composited premultiplied-by-coverage onto transparent
        straight = np.where(self.alpha[..., None] > 1e-4, self.color / np.maximum(self.alpha, 1e-4)[..., None], 0.0)
        return Sprite(self.y0, self.x0, np.clip(straight, 0, 1).astype(np.float32), self.alpha)


def _noise_tint(patch: Patch, color: Color, amount: float, cell: float) -> np.ndarray:
    n = value_noise(patch.rng, patch.shape, cell, 2)
    return np.clip(np.asarray(color, np.float32) * (1.0 + amount * n[..., None]), 0, 1)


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


def _pick_color(rng: np.random.Generator, spec: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]) -> Color:
    (h0, h1), (s0, s1), (v0, v1) = spec
    return hsv(rng.uniform(h0, h1), rng.uniform(s0, s1), rng.uniform(v0, v1))


# ----------------------------------------------------------------------------------------------
# top views: each draws into a Patch centred on (cx, cy) fitting a (length, width) box at `angle`
# ----------------------------------------------------------------------------------------------
def _egg(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    brown = bool(rng.random() < 0.5)
    color = (
        hsv(rng.uniform(0.06, 0.09), rng.uniform(0.35, 0.55), rng.uniform(0.7, 0.88))
        if brown
        else hsv(0.1, rng.uniform(0.03, 0.1), rng.uniform(0.9, 0.98))
    )
    r = min(L, W) / 2
    rx, ry = r * rng.uniform(1.0, 1.12), r * rng.uniform(0.88, 1.0)
    cov = p.cover(ellipse_polygon(cx, cy, rx, ry, ang))
    p.part(cov, _noise_tint(p, color, 0.04, 3.0), height=p.ellipse_height(cx, cy, rx, ry, ang, r), specular=0.15, shininess=14)
    return {"color": as_list(color), "brown": brown}


def _fruit(
    p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, variety: str | None = None
) -> dict[str, Any]:
    variety = variety or str(rng.choice(["red apple", "green apple", "orange", "lemon", "plum", "peach"]))
    color = _pick_color(rng, FRUITS[variety])
    r = min(L, W) / 2
    aspect = 1.25 if variety == "lemon" else rng.uniform(1.0, 1.08)
    cov = p.cover(ellipse_polygon(cx, cy, r, r / aspect, ang))
    fruit_height = p.ellipse_height(cx, cy, r, r / aspect, ang, r)
    pitted = variety in ("orange", "tangerine", "lemon")
    albedo = _noise_tint(p, color, 0.08 if pitted else 0.05, 1.5 if pitted else 5.0)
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


def _pepper(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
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


def _muffin(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2
    paper = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.6), rng.uniform(0.75, 0.98))
    xx, yy = p.grid()
    ridges = 0.85 + 0.15 * np.sin(np.arctan2(yy - cy, xx - cx) * int(rng.integers(18, 30)))
    cup = p.cover(ellipse_polygon(cx, cy, r, r))
    p.part(cup, np.asarray(paper, np.float32) * ridges[..., None], height=bevel_height(cup, r * 0.15, r * 0.15), specular=0.05)
    crumb = hsv(rng.uniform(0.05, 0.09), rng.uniform(0.5, 0.8), rng.uniform(0.35, 0.75))
    tx, ty = cx + rng.uniform(-1, 1), cy + rng.uniform(-1, 1)
    top = p.cover(ellipse_polygon(tx, ty, r * 0.86, r * 0.84, ang))
    albedo = _noise_tint(p, crumb, 0.18, max(1.5, r * 0.12))
    chips = (value_noise(p.rng, p.shape, max(1.5, r * 0.1), 1) > 1.0).astype(np.float32)
    chip_color = np.asarray((0.25, 0.13, 0.07) if rng.random() < 0.6 else (0.2, 0.2, 0.45), np.float32)
    albedo = albedo * (1 - chips[..., None]) + chip_color * chips[..., None]
    height = p.ellipse_height(tx, ty, r * 0.86, r * 0.84, ang, r * 0.6) + 0.8 * r * 0.08 * value_noise(
        p.rng, p.shape, max(1.5, r * 0.15), 2
    )
    p.part(top, albedo, height=height, specular=0.04, shininess=8)
    return {"paper": as_list(paper), "crumb": as_list(crumb)}


def _disc(p: Patch, cx: float, cy: float, r: float, color: Color, bevel: float, spec: float, shin: float = 25.0) -> np.ndarray:
    cov = p.cover(ellipse_polygon(cx, cy, r, r))
    p.part(cov, color, height=bevel_height(cov, bevel, bevel), specular=spec, shininess=shin)
    return cov


def _ring(p: Patch, cx: float, cy: float, r_out: float, r_in: float) -> np.ndarray:
    return np.clip(p.cover(ellipse_polygon(cx, cy, r_out, r_out)) - p.cover(ellipse_polygon(cx, cy, r_in, r_in)), 0, 1)


def _bead(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    color = hsv(rng.uniform(0, 1), rng.uniform(0.5, 1.0), rng.uniform(0.6, 1.0))
    r = min(L, W) / 2
    cov = p.cover(ellipse_polygon(cx, cy, r, r))
    p.part(cov, color, height=p.ellipse_height(cx, cy, r, r, 0.0, r), specular=0.55, shininess=40)
    p.part(p.cover(ellipse_polygon(cx, cy, r * 0.22, r * 0.22)), tuple(np.asarray(color) * 0.3), dome=-r * 0.2, specular=0.0)
    return {"color": as_list(color)}


def _coin(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    metal = str(rng.choice(["gold", "silver", "copper"]))
    color = {"gold": hsv(0.12, 0.55, 0.85), "silver": hsv(0.6, 0.05, 0.8), "copper": hsv(0.06, 0.6, 0.7)}[metal]
    r = min(L, W) / 2
    _disc(p, cx, cy, r, color, r * 0.12, 0.5, 30)
    p.part(_ring(p, cx, cy, r * 0.84, r * 0.78), tuple(np.asarray(color) * 0.8), dome=-1.0, specular=0.3)
    p.part(p.cover(ellipse_polygon(cx, cy, r * 0.35, r * 0.25, ang)), tuple(np.asarray(color) * 0.92), dome=r * 0.3, specular=0.4)
    return {"metal": metal}


def _pill(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    if rng.random() < 0.5:
        color = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.4), rng.uniform(0.85, 1.0))
        r = min(L, W) / 2 * 0.8
        _disc(p, cx, cy, r, color, r * 0.5, 0.15)
        line = p.cover(rounded_rect_polygon(cx, cy, 1.9 * r, max(1.0, r * 0.12), 0, ang))
        p.flat(line * 0.5, tuple(np.asarray(color) * 0.7))
        return {"shape": "tablet", "color": as_list(color)}
    return _capsule(p, cx, cy, L, W, ang, rng)


def _capsule(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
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


def _ice_cube(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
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


def _chocolate(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    color = hsv(rng.uniform(0.04, 0.07), rng.uniform(0.5, 0.8), rng.uniform(0.18, 0.45))
    s = min(L, W)
    round_ = bool(rng.random() < 0.4)
    cov = p.cover(ellipse_polygon(cx, cy, s / 2, s / 2) if round_ else rounded_rect_polygon(cx, cy, s, s, s * 0.15, ang))
    p.part(cov, color, height=bevel_height(cov, s * 0.25, s * 0.2), specular=0.25, shininess=30)
    drizzle = p.cover(capsule_polygon(cx - s * 0.3, cy - s * 0.1, cx + s * 0.3, cy + s * 0.1, max(0.8, s * 0.04)))
    p.part(drizzle, jitter_color(rng, (0.85, 0.75, 0.6), 0.1), dome=1.0, specular=0.2)
    return {"color": as_list(color), "round": round_}


def _bottle(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    glass = hsv(float(rng.choice([0.3, 0.08, 0.55, 0.0])), rng.uniform(0.2, 0.7), rng.uniform(0.35, 0.85))
    cap = hsv(rng.uniform(0, 1), rng.uniform(0.4, 0.9), rng.uniform(0.5, 0.95))
    r = min(L, W) / 2
    body = p.cover(ellipse_polygon(cx, cy, r, r))
    p.part(body, glass, height=p.ellipse_height(cx, cy, r, r, 0.0, r), specular=0.6, shininess=45)
    p.part(_ring(p, cx, cy, r * 0.5, r * 0.4), tuple(np.asarray(glass) * 0.8), dome=r * 0.05, specular=0.3)
    _disc(p, cx, cy, r * 0.36, cap, r * 0.08, 0.3)
    return {"glass": as_list(glass), "cap": as_list(cap)}


def _can(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2
    band = hsv(rng.uniform(0, 1), rng.uniform(0.6, 1.0), rng.uniform(0.5, 0.9))
    _side(p, cx, cy, r, r, band, 0.45)
    p.part(p.cover(ellipse_polygon(cx, cy, r, r)), band, dome=r * 0.25, specular=0.4)
    metal = (0.78, 0.79, 0.8)
    _disc(p, cx, cy, r * 0.9, metal, r * 0.1, 0.5)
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


def _side(p: Patch, cx: float, cy: float, r_top: float, r_bottom: float, color: Color, specular: float = 0.3) -> None:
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


def _cup_like(
    p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, kind: str, style: str | None = None
) -> dict[str, Any]:
    r = min(L, W) / 2
    if kind == "mug" or (kind == "cup" and style != "takeaway"):
        has_handle = True
        body = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.7), rng.uniform(0.5, 0.97))
        r_body = r * (0.78 if kind == "mug" else 0.82)
        _side(p, cx, cy, r_body, r_body * (0.97 if kind == "mug" else 0.7), body, 0.35)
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
        _side(p, cx, cy, r, r * 0.75, sleeve, 0.05)
        p.part(p.cover(ellipse_polygon(cx, cy, r, r)), sleeve, dome=r * 0.1, specular=0.05)
        lid_cov = p.cover(ellipse_polygon(cx, cy, r * 0.9, r * 0.9))
        p.part(lid_cov, lid, height=bevel_height(lid_cov, r * 0.2, r * 0.1), specular=0.35)
        p.part(_ring(p, cx, cy, r * 0.62, r * 0.52), tuple(np.asarray(lid) * 0.9), dome=r * 0.05, specular=0.3)
        a = np.deg2rad(ang)
        p.flat(
            p.cover(rounded_rect_polygon(cx + np.cos(a) * r * 0.72, cy + np.sin(a) * r * 0.72, r * 0.3, r * 0.09, r * 0.04, ang + 90)),
            (0.1, 0.08, 0.07),
        )
        return {"style": "takeaway", "lid": as_list(lid), "sleeve": as_list(sleeve)}
    # glass: thin rim, pale interior with a bright highlight arc
    tint = hsv(rng.uniform(0.45, 0.6), rng.uniform(0.03, 0.15), rng.uniform(0.8, 0.95))
    _side(p, cx, cy, r * 0.9, r * 0.8, tuple(np.asarray(tint) * 0.95), 0.35)
    rim = p.cover(ellipse_polygon(cx, cy, r * 0.9, r * 0.9))
    p.part(rim, tint, dome=r * 0.08, specular=0.8, shininess=60)
    inner = p.cover(ellipse_polygon(cx, cy, r * 0.82, r * 0.82))
    p.part(inner, tuple(np.asarray(tint) * 0.92), height=-dome_height(inner, r * 0.8, r * 0.3), specular=0.6, shininess=50)
    p.flat(np.clip(_ring(p, cx - r * 0.1, cy - r * 0.1, r * 0.6, r * 0.52), 0, 1) * 0.5, (1.0, 1.0, 1.0))
    return {"style": "glass", "tint": as_list(tint)}


def _candle(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2
    _disc(p, cx, cy, r, (0.8, 0.8, 0.82), r * 0.1, 0.6)
    wax = hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.4), rng.uniform(0.85, 1.0))
    wc = p.cover(ellipse_polygon(cx, cy, r * 0.86, r * 0.86))
    p.part(wc, wax, height=-bevel_height(wc, r * 0.1, r * 0.05), specular=0.1)
    p.part(p.cover(capsule_polygon(cx, cy, cx + r * 0.08, cy + r * 0.05, max(0.8, r * 0.05))), (0.1, 0.1, 0.1), dome=1.0, specular=0.0)
    return {"wax": as_list(wax)}


def _cylinder(
    p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, wood: bool = False
) -> dict[str, Any]:
    r = min(L, W) / 2
    color = (
        hsv(rng.uniform(0.07, 0.1), rng.uniform(0.35, 0.55), rng.uniform(0.6, 0.85))
        if wood or rng.random() < 0.4
        else hsv(rng.uniform(0, 1), rng.uniform(0.5, 0.9), rng.uniform(0.55, 0.9))
    )
    cov = p.cover(ellipse_polygon(cx, cy, r, r))
    albedo = _noise_tint(p, color, 0.06, 2.0)
    # concentric growth rings on the end grain of wooden pegs
    if wood:
        xx, yy = p.grid()
        rings = 0.5 + 0.5 * np.sin(np.hypot(xx - cx, yy - cy) * (2 * np.pi / max(2.0, r * 0.25)))
        albedo = albedo * (0.92 + 0.08 * rings[..., None])
    p.part(cov, albedo, height=bevel_height(cov, r * 0.25, r * 0.2), specular=0.15)
    return {"color": as_list(color), "wood": wood}


def _lipstick(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2
    tube = (0.82, 0.68, 0.3) if rng.random() < 0.5 else (0.12, 0.12, 0.13)
    _disc(p, cx, cy, r, tube, r * 0.2, 0.6)
    stick = hsv(rng.uniform(0.93, 1.02), rng.uniform(0.6, 0.9), rng.uniform(0.5, 0.9))
    sc = p.cover(ellipse_polygon(cx, cy, r * 0.62, r * 0.62))
    p.part(sc, stick, height=dome_height(sc, r * 0.6, r * 0.6) + np.float32(0), specular=0.5)
    return {"tube": as_list(tube), "stick": as_list(stick)}


def _jewelry(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    r = min(L, W) / 2 * 0.8
    metal = (0.9, 0.75, 0.35) if rng.random() < 0.55 else (0.82, 0.83, 0.86)
    band = _ring(p, cx, cy, r, r * 0.72)
    p.part(band, metal, dome=r * 0.14, specular=0.8, shininess=40)
    gem = hsv(float(rng.choice([0.0, 0.33, 0.6, 0.8])), rng.uniform(0.5, 0.9), rng.uniform(0.6, 1.0))
    a = np.deg2rad(ang)
    gx, gy = cx + np.cos(a) * r * 0.86, cy + np.sin(a) * r * 0.86
    p.part(p.cover(ellipse_polygon(gx, gy, r * 0.3, r * 0.3)), metal, dome=r * 0.2, specular=0.6)
    p.part(p.cover(ellipse_polygon(gx, gy, r * 0.22, r * 0.22)), gem, dome=r * 0.2, specular=0.9, shininess=60)
    return {"metal": as_list(metal), "gem": as_list(gem)}


def _axis(cx: float, cy: float, ang: float) -> Callable[[float, float], tuple[float, float]]:
    """Local (u along the object, v across) -> scene (x, y)."""
    a = np.deg2rad(ang)
    ca, sa = np.cos(a), np.sin(a)
    return lambda u, v: (cx + ca * u - sa * v, cy + sa * u + ca * v)


def _battery(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = _axis(cx, cy, ang)
    r = min(W / 2, L * 0.18)
    half = L / 2 - r * 0.2
    body = hsv(float(rng.choice([0.0, 0.6, 0.08, 0.3])), rng.uniform(0.0, 0.8), rng.uniform(0.15, 0.6))
    top = (0.85, 0.55, 0.2) if rng.random() < 0.5 else (0.75, 0.76, 0.78)
    p.part(p.cover(capsule_polygon(*at(-half * 0.92, 0), *at(half * 0.92, 0), r * 0.35)), (0.75, 0.75, 0.77), dome=r * 0.3, specular=0.5)
    p.part(p.cover(rounded_rect_polygon(*at(-half * 0.05, 0), 1.8 * half, 2 * r, r * 0.15, ang)), body, dome=r, specular=0.4)
    p.part(p.cover(rounded_rect_polygon(*at(half * 0.7, 0), 0.4 * half, 2 * r, r * 0.15, ang)), top, dome=r, specular=0.5)
    return {"body": as_list(body), "top": as_list(top)}


def _pen(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = _axis(cx, cy, ang)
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


def _tube(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = _axis(cx, cy, ang)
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


def _utensil(
    p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, which: str | None = None
) -> dict[str, Any]:
    which = which or str(rng.choice(["spoon", "fork", "knife"]))
    at = _axis(cx, cy, ang)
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


def _tool(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = _axis(cx, cy, ang)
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


def _glove(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = _axis(cx, cy, ang)
    color = hsv(rng.uniform(0, 1), rng.uniform(0.2, 0.8), rng.uniform(0.3, 0.9))
    half, hw = L / 2, W / 2
    parts = [rounded_rect_polygon(*at(-half * 0.25, 0), half * 1.3, hw * 1.6, hw * 0.4, ang)]
    for k in range(4):
        v = (k - 1.5) / 1.5 * hw * 0.6
        length = half * (0.55 - 0.1 * abs(k - 1.5) / 1.5)
        parts.append(capsule_polygon(*at(half * 0.3, v), *at(half * 0.3 + length, v), hw * 0.18))
    parts.append(capsule_polygon(*at(-half * 0.1, hw * 0.7), *at(half * 0.25, hw * 1.0), hw * 0.18))
    cov = np.clip(sum(p.cover(q) for q in parts), 0, 1)
    p.part(cov, _noise_tint(p, color, 0.08, 1.5), dome=hw * 0.4, specular=0.05)
    return {"color": as_list(color)}


def _key(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    at = _axis(cx, cy, ang)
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


def _flat_box(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator, kind: str) -> dict[str, Any]:
    at = _axis(cx, cy, ang)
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


def _food(p: Patch, cx: float, cy: float, L: float, W: float, ang: float, rng: np.random.Generator) -> dict[str, Any]:
    which = str(rng.choice(["fruit", "muffin", "cookie", "sandwich", "broccoli", "egg"]))
    if which == "fruit":
        return {"food": which, **_fruit(p, cx, cy, L, W, ang, rng)}
    if which == "muffin":
        return {"food": which, **_muffin(p, cx, cy, L, W, ang, rng)}
    if which == "egg":
        return {"food": which, **_egg(p, cx, cy, L, W, ang, rng)}
    r = min(L, W) / 2
    if which == "cookie":
        color = hsv(rng.uniform(0.07, 0.1), rng.uniform(0.5, 0.7), rng.uniform(0.6, 0.8))
        cov = p.cover(ellipse_polygon(cx, cy, r, r * rng.uniform(0.92, 1.0), ang))
        albedo = _noise_tint(p, color, 0.12, 2.0)
        chips = (value_noise(p.rng, p.shape, max(1.5, r * 0.12), 1) > 1.1).astype(np.float32)
        albedo = albedo * (1 - chips[..., None]) + np.float32(0.2) * chips[..., None]
        p.part(cov, albedo, height=bevel_height(cov, r * 0.3, r * 0.15), specular=0.03)
        return {"food": which, "color": as_list(color)}
    if which == "sandwich":
        at = _axis(cx, cy, ang)
        tri = np.array([at(-r, -r * 0.9), at(r, -r * 0.9), at(-r, r * 0.95)])
        crust = hsv(0.08, 0.6, 0.65)
        c = p.cover(tri)
        p.part(c, crust, height=bevel_height(c, r * 0.2, r * 0.2), specular=0.02)
        inner = p.cover(np.array([at(-r * 0.82, -r * 0.75), at(r * 0.55, -r * 0.75), at(-r * 0.82, r * 0.55)]))
        p.part(inner, _noise_tint(p, (0.95, 0.88, 0.7), 0.08, 1.5), height=bevel_height(inner, r * 0.2, r * 0.1) + 2.0, specular=0.02)
        return {"food": which}
    green = hsv(rng.uniform(0.25, 0.33), rng.uniform(0.6, 0.8), rng.uniform(0.35, 0.6))
    for k in range(7):
        a = k * 2 * np.pi / 7 + rng.uniform(-0.2, 0.2)
        rr = r * (0.55 if k else 0.0)
        c = p.cover(ellipse_polygon(cx + rr * np.cos(a), cy + rr * np.sin(a), r * 0.42, r * 0.42))
        p.part(c, _noise_tint(p, green, 0.2, 1.2), dome=r * 0.4, specular=0.05)
    return {"food": "broccoli", "color": as_list(green)}


_TOP: dict[str, Callable[..., dict[str, Any]]] = {
    "egg": _egg, "fruit": _fruit, "tangerine": lambda *a: _fruit(*a, variety="tangerine"),
    "peach": lambda *a: _fruit(*a, variety="peach"), "pepper": _pepper, "muffin": _muffin, "bead": _bead,
    "coin": _coin, "pill": _pill, "capsule": _capsule, "ice_cube": _ice_cube, "chocolate": _chocolate,
    "bottle": _bottle, "can": _can, "cup": lambda *a, **k: _cup_like(*a, kind="cup", **k),
    "mug": lambda *a, **k: _cup_like(*a, kind="mug", **k), "glass": lambda *a, **k: _cup_like(*a, kind="glass", **k),
    "candle": _candle, "cylinder": _cylinder, "peg": lambda *a: _cylinder(*a, wood=True), "lipstick": _lipstick,
    "jewelry": _jewelry, "battery": _battery, "pen": _pen, "tube": _tube, "utensil": _utensil, "tool": _tool,
    "glove": _glove, "key": _key, "cards": lambda *a: _flat_box(*a, kind="cards"),
    "notepad": lambda *a: _flat_box(*a, kind="notepad"), "block": lambda *a: _flat_box(*a, kind="block"),
    "toy_car": lambda *a: _flat_box(*a, kind="toy_car"), "wood": lambda *a: _flat_box(*a, kind="wood"),
    "box": lambda *a: _flat_box(*a, kind="box"), "food": _food,
}
# height above the support, as a fraction of the object's smaller footprint side (cast-shadow length)
_HEIGHT = {"egg": 0.6, "fruit": 0.5, "muffin": 0.5, "bottle": 1.0, "cup": 0.8, "mug": 0.8, "glass": 0.9, "can": 0.8, "candle": 0.3}


def draw_top(
    kind: str, rng: np.random.Generator, light: Light, cx: float, cy: float, length: float, width: float, angle: float, **style: Any
) -> tuple[Sprite, float, dict[str, Any]]:
    """Draw ``kind`` seen from above in a (length x width) footprint centred at (cx, cy), rotated by
    ``angle`` degrees (length along the angle). Returns (sprite, height px, params).

    ``style["rise"]`` (px, optional): the object's top appears that far above its base, so a
    standing cup / mug / glass / can shows its side below (cx, cy) down to (cx, cy + rise)."""
    if kind not in _TOP:
        raise ValueError(f"unknown pick object kind {kind!r} (known: {', '.join(sorted(_TOP))})")
    rise = float(style.pop("rise", 0.0))
    extent = max(length, width) * 0.62 + 2
    # the patch also covers the side of a standing object, below its top
    patch = Patch(cx, cy + rise / 2, extent, extent + rise / 2, light, rng)
    patch.rise = rise if kind in SIDE_KINDS else 0.0
    params = _TOP[kind](patch, cx, cy, length, width, angle, rng, **style)
    if patch.rise:
        params["rise"] = round(rise, 2)
    height = _HEIGHT.get(kind, 0.25) * min(length, width)
    return (
        patch.sprite(),
        height,
        {
            "kind": kind,
            "center": [round(cx, 2), round(cy, 2)],
            "footprint": [round(length, 2), round(width, 2)],
            "angle": round(angle, 2),
            **params,
        },
    )


# ----------------------------------------------------------------------------------------------
# upright (front views)
# ----------------------------------------------------------------------------------------------
def draw_upright(
    kind: str, rng: np.random.Generator, light: Light, base_x: float, base_y: float, height: float, width: float, lean_deg: float
) -> tuple[Sprite, dict[str, Any]]:
    """Draw ``kind`` standing on the point (base_x, base_y), ``height`` px tall and ``width`` px wide,
    leaning by ``lean_deg`` (clockwise). The caller hides the part below the support (occlusion)."""
    extent = max(height, width) + 4
    patch = Patch(base_x, base_y, extent, extent, light, rng)
    up = _axis(base_x, base_y, -90.0 + lean_deg)  # u goes up along the object, v across
    params: dict[str, Any] = {
        "kind": kind,
        "base": [round(base_x, 2), round(base_y, 2)],
        "height": round(height, 2),
        "width": round(width, 2),
        "lean": round(lean_deg, 2),
    }
    if kind == "bread":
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
        from datagen.render.draw import inner_distance

        dist = inner_distance(cov)
        crust_w = max(1.5, width * 0.06)
        t = np.clip((dist - crust_w * 0.6) / (crust_w * 0.6), 0, 1)
        pores = value_noise(patch.rng, patch.shape, max(1.2, width * 0.03), 2)
        albedo = mix(tuple(crust), tuple(crumb), t) * (1.0 + 0.07 * pores[..., None] * t[..., None])
        patch.part(cov, np.clip(albedo, 0, 1), height=bevel_height(cov, crust_w * 1.5, crust_w), specular=0.02)
        params.update({"toast": round(float(toast), 3)})
    elif kind == "book":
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
        params.update({"color": as_list(color)})
    elif kind == "pen":
        pen_params = _pen(patch, *up(height / 2, 0), height, width, -90.0 + lean_deg, rng)
        params.update(pen_params)
    elif kind == "utensil":
        params.update(_utensil(patch, *up(height / 2, 0), height, width * 3.0, -90.0 + lean_deg, rng))
    elif kind in ("plant", "flower"):
        stem_color = np.asarray(hsv(rng.uniform(0.25, 0.35), rng.uniform(0.5, 0.8), rng.uniform(0.3, 0.55)))
        stems = int(rng.integers(3, 6)) if kind == "plant" else int(rng.integers(1, 4))
        for k in range(stems):
            spread = (k - (stems - 1) / 2) * (18.0 if kind == "plant" else 12.0) + rng.uniform(-6, 6)
            top = _axis(base_x, base_y, -90.0 + lean_deg + spread)
            length = height * rng.uniform(0.75, 1.0)
            patch.part(
                patch.cover(capsule_polygon(base_x, base_y, *top(length, 0), max(1.1, width * 0.05))),
                tuple(stem_color),
                dome=1.0,
                specular=0.05,
            )
            if kind == "plant":
                for u in np.linspace(0.6, 1.0, 3):
                    side = 1 if rng.random() < 0.5 else -1
                    lx, ly = top(length * u, 0)
                    leaf = rotate_points(
                        ellipse_polygon(lx, ly, max(2.0, width * 0.45), max(1.2, width * 0.16)),
                        lx,
                        ly,
                        -90.0 + lean_deg + spread + side * 50,
                    )
                    leaf = leaf + np.array(top(0, side * width * 0.35)) - (base_x, base_y)
                    patch.part(patch.cover(leaf), tuple(np.clip(stem_color * rng.uniform(0.9, 1.4), 0, 1)), dome=width * 0.08, specular=0.1)
            else:
                fx, fy = top(length, 0)
                petal = hsv(rng.uniform(0, 1), rng.uniform(0.4, 0.9), rng.uniform(0.7, 1.0))
                n_petals = int(rng.integers(5, 9))
                for j in range(n_petals):
                    a = j * 360.0 / n_petals
                    q = _axis(fx, fy, a)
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
                params.setdefault("petals", []).append(as_list(petal))
        params.update({"stems": stems})
    else:
        raise ValueError(f"unknown upright pick object kind {kind!r} (known: {', '.join(UPRIGHT_KINDS)})")
    return patch.sprite(), params
