"""Shared drawing utilities of the procedural renderer: shapes, height fields, shading, textures.

Conventions: colours are float32 RGB in [0, 1]; alpha / coverage maps are float32 (h, w) in [0, 1];
boolean masks are (h, w). Shapes are drawn antialiased with cv2 at 1/16 px precision (``SHIFT``).
The light is a unit vector ``(lx, ly, lz)`` in image axes (x right, y down, z towards the viewer).
Everything is vectorised numpy / cv2; nothing here loops over pixels.
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from slotnet.imageio import exact_distance

SHIFT = 4  # cv2 fixed-point bits: coordinates are multiplied by 16
_SCALE = 1 << SHIFT
Color = tuple[float, float, float]


# ----------------------------------------------------------------------------------------------
# shapes -> coverage
# ----------------------------------------------------------------------------------------------
def _pts(points: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(points, dtype=np.float64) * _SCALE).astype(np.int32).reshape(-1, 1, 2)


def poly_coverage(shape: tuple[int, int], polygons: Sequence[np.ndarray]) -> np.ndarray:
    """Antialiased coverage (h, w) float32 of filled polygons (each (n, 2) float xy)."""
    canvas = np.zeros(shape, np.uint8)
    # one call per polygon: a single fillPoly of overlapping polygons would XOR their overlap
    for polygon in polygons:
        cv2.fillPoly(canvas, [_pts(polygon)], 255, cv2.LINE_AA, SHIFT)
    return canvas.astype(np.float32) * (1.0 / 255.0)


def ellipse_polygon(cx: float, cy: float, rx: float, ry: float, angle_deg: float = 0.0, n: int = 72) -> np.ndarray:
    """(n, 2) xy points of an ellipse."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ca, sa = np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))
    x, y = rx * np.cos(t), ry * np.sin(t)
    return np.stack([cx + ca * x - sa * y, cy + sa * x + ca * y], axis=1)


def rounded_rect_polygon(cx: float, cy: float, w: float, h: float, radius: float, angle_deg: float = 0.0, n_corner: int = 8) -> np.ndarray:
    """(4 * n_corner, 2) xy points of a rounded rectangle of size w x h centred at (cx, cy), rotated."""
    radius = float(max(0.0, min(radius, w / 2 - 1e-3, h / 2 - 1e-3)))
    hw, hh = w / 2 - radius, h / 2 - radius
    pts = []
    for (sx, sy, a0) in ((1, 1, 0.0), (-1, 1, 90.0), (-1, -1, 180.0), (1, -1, 270.0)):
        t = np.deg2rad(a0 + np.linspace(0.0, 90.0, n_corner))
        pts.append(np.stack([sx * hw + radius * np.cos(t), sy * hh + radius * np.sin(t)], axis=1))
    local = np.concatenate(pts, axis=0)
    ca, sa = np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))
    return np.stack([cx + ca * local[:, 0] - sa * local[:, 1], cy + sa * local[:, 0] + ca * local[:, 1]], axis=1)


def capsule_polygon(x0: float, y0: float, x1: float, y1: float, r0: float, r1: float | None = None, n: int = 12) -> np.ndarray:
    """A stadium / tapered capsule from (x0, y0) to (x1, y1) with end radii r0, r1."""
    r1 = r0 if r1 is None else r1
    ang = np.arctan2(y1 - y0, x1 - x0)
    t1 = ang + np.linspace(-np.pi / 2, np.pi / 2, n)
    t0 = ang + np.linspace(np.pi / 2, 3 * np.pi / 2, n)
    end1 = np.stack([x1 + r1 * np.cos(t1), y1 + r1 * np.sin(t1)], axis=1)
    end0 = np.stack([x0 + r0 * np.cos(t0), y0 + r0 * np.sin(t0)], axis=1)
    return np.concatenate([end1, end0], axis=0)


def rotate_points(points: np.ndarray, cx: float, cy: float, angle_deg: float) -> np.ndarray:
    ca, sa = np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))
    d = np.asarray(points, np.float64) - (cx, cy)
    return np.stack([cx + ca * d[:, 0] - sa * d[:, 1], cy + sa * d[:, 0] + ca * d[:, 1]], axis=1)


# ----------------------------------------------------------------------------------------------
# height fields and shading
# ----------------------------------------------------------------------------------------------
def inner_distance(coverage: np.ndarray) -> np.ndarray:
    """Distance (px, float32) from each inside pixel to the shape's edge; 0 outside."""
    inside = (coverage >= 0.5).astype(np.uint8)
    # the exact Euclidean transform: the 5x5 approximation leaves facets that show in the shading
    return exact_distance(inside) + (coverage - 0.5).clip(0, 0.5)


def dome_height(coverage: np.ndarray, radius: float, height: float) -> np.ndarray:
    """Rounded (sphere-like) profile: 0 at the edge, ``height`` from ``radius`` px inwards."""
    t = np.clip(inner_distance(coverage) / max(radius, 1e-3), 0.0, 1.0)
    return (height * np.sqrt(1.0 - (1.0 - t) ** 2)).astype(np.float32)


def bevel_height(coverage: np.ndarray, width: float, height: float) -> np.ndarray:
    """Flat top with a rounded bevel ``width`` px wide."""
    t = np.clip(inner_distance(coverage) / max(width, 1e-3), 0.0, 1.0)
    return (height * np.sqrt(1.0 - (1.0 - t) ** 2)).astype(np.float32)


def normals(height: np.ndarray) -> np.ndarray:
    """Unit normals (h, w, 3) of a height field (px units)."""
    height = np.asarray(height, np.float32)
    gx = cv2.Sobel(height, cv2.CV_32F, 1, 0, ksize=3) * 0.125
    gy = cv2.Sobel(height, cv2.CV_32F, 0, 1, ksize=3) * 0.125
    inv = 1.0 / np.sqrt(gx * gx + gy * gy + 1.0)
    return np.stack([-gx * inv, -gy * inv, inv], axis=-1)


@dataclass(frozen=True)
class Light:
    """Directional light + ambient. ``direction`` points from the surface towards the light."""

    direction: tuple[float, float, float]
    ambient: float = 0.45
    diffuse: float = 0.65
    specular_gain: float = 1.0  # multiplies every material's highlight (domain randomization)

    @staticmethod
    def from_angles(azimuth_deg: float, elevation_deg: float, ambient: float = 0.45) -> "Light":
        az, el = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
        d = (float(np.cos(el) * np.cos(az)), float(np.cos(el) * np.sin(az)), float(np.sin(el)))
        return Light(d, ambient, 1.1 - ambient)

    def shadow_offset(self, height_px: float) -> tuple[float, float]:
        """Where a point ``height_px`` above the surface casts its shadow, relative (dx, dy)."""
        lx, ly, lz = self.direction
        k = height_px / max(lz, 0.2)
        return -lx * k, -ly * k


def shade(height: np.ndarray, light: Light, specular: float = 0.0, shininess: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """Lambert factor (h, w) and Blinn-Phong highlight (h, w) of a height field (viewer along +z)."""
    n = normals(height)
    to_light = np.asarray(light.direction, np.float32)
    lambert = np.clip(n @ to_light, 0.0, 1.0)
    factor = light.ambient + light.diffuse * lambert
    if specular <= 0:
        return factor.astype(np.float32), np.zeros_like(factor, dtype=np.float32)
    half = to_light + np.array([0.0, 0.0, 1.0], np.float32)
    half /= np.linalg.norm(half)
    spec = specular * light.specular_gain * np.clip(n @ half, 0.0, 1.0) ** shininess
    return factor.astype(np.float32), spec.astype(np.float32)


def apply_shading(albedo: np.ndarray, factor: np.ndarray, spec: np.ndarray) -> np.ndarray:
    """albedo (h, w, 3) * factor + spec (white), clipped to [0, 1]."""
    return np.clip(albedo * factor[..., None] + spec[..., None], 0.0, 1.0)


# ----------------------------------------------------------------------------------------------
# textures (generated at low resolution and upsampled: fast at any size)
# ----------------------------------------------------------------------------------------------
def value_noise(rng: np.random.Generator, shape: tuple[int, int], cell_px: float, octaves: int = 3) -> np.ndarray:
    """Fractal value noise (h, w) float32, roughly zero-mean, unit-ish amplitude."""
    h, w = shape
    out = np.zeros(shape, np.float32)
    amp, total = 1.0, 0.0
    for _ in range(octaves):
        gh, gw = max(2, int(np.ceil(h / cell_px)) + 2), max(2, int(np.ceil(w / cell_px)) + 2)
        grid = rng.standard_normal((gh, gw)).astype(np.float32)
        big = cv2.resize(grid, (int(gw * cell_px), int(gh * cell_px)), interpolation=cv2.INTER_CUBIC)
        out += amp * big[:h, :w]
        total += amp
        amp *= 0.5
        cell_px = max(1.0, cell_px / 2.0)
    return out / total


def wood_texture(
    rng: np.random.Generator, shape: tuple[int, int], dark: Color, light: Color, angle_deg: float, ring_px: float
) -> np.ndarray:
    """Wood grain (h, w, 3): long, gently wavering stripes along ``angle_deg`` with fibre streaks."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    a = np.deg2rad(angle_deg)
    across = -np.sin(a) * xx + np.cos(a) * yy
    along = np.cos(a) * xx + np.sin(a) * yy
    # the stripes waver slowly along the grain and a little across it
    warp = value_noise(rng, shape, max(16.0, ring_px * 10), 2) * ring_px * 1.2 + np.sin(along / max(8.0, ring_px * 12)) * ring_px * 0.5
    t = 0.5 + 0.5 * np.sin((across + warp) * (2 * np.pi / ring_px))
    streaks = cv2.blur(rng.standard_normal(shape).astype(np.float32), (max(3, int(ring_px * 3)) | 1, 1))
    t = np.clip(t ** 2.5 * 0.8 + 0.25 * streaks + 0.1, 0, 1)
    return mix(dark, light, 1.0 - t)


def mix(a: Color, b: Color, t: np.ndarray) -> np.ndarray:
    """Per-pixel lerp between two colours: (h, w) -> (h, w, 3)."""
    a_, b_ = np.asarray(a, np.float32), np.asarray(b, np.float32)
    return a_ + (b_ - a_) * t[..., None].astype(np.float32)


def material_albedo(rng: np.random.Generator, material: str, base: Color, shape: tuple[int, int], scale_px: float) -> np.ndarray:
    """Albedo texture (h, w, 3) of a placement-object material; ``scale_px`` ~ size of a feature."""
    base_arr = np.asarray(base, np.float32)
    if material == "wood":
        dark = tuple(base_arr * 0.72)
        return wood_texture(rng, shape, dark, tuple(np.minimum(base_arr * 1.1, 1.0)), float(rng.uniform(-8, 8)), max(4.0, scale_px * 0.15))
    if material == "metal":
        # brushed metal: noise smeared along x
        noise = rng.standard_normal(shape).astype(np.float32)
        noise = cv2.blur(noise, (max(3, int(scale_px * 0.6)) | 1, 1)) * 2.0
        return np.clip(base_arr + 0.06 * noise[..., None], 0, 1)
    if material in ("cardboard", "cork"):
        fine = rng.standard_normal(shape).astype(np.float32)
        fine = cv2.GaussianBlur(fine, (0, 0), 0.8)
        coarse = value_noise(rng, shape, max(4.0, scale_px * 0.3), 2)
        amount = 0.11 if material == "cork" else 0.045
        tex = base_arr * (1.0 + amount * fine[..., None] + 0.05 * coarse[..., None])
        if material == "cork":
            speck = (value_noise(rng, shape, 2.5, 1) > 0.9).astype(np.float32)
            tex *= (1.0 - 0.25 * speck)[..., None]
        return np.clip(tex, 0, 1)
    if material in ("fabric", "velvet", "wicker"):
        yy, xx = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float32)
        period = 3.0 if material != "wicker" else max(5.0, scale_px * 0.08)
        weave = np.sin(xx * (2 * np.pi / period)) * np.sin(yy * (2 * np.pi / period))
        amount = 0.05 if material == "velvet" else (0.08 if material == "fabric" else 0.22)
        tex = base_arr * (1.0 + amount * weave[..., None] + 0.04 * value_noise(rng, shape, 6.0, 2)[..., None])
        return np.clip(tex, 0, 1)
    # plastic, clear_plastic, silicone, ceramic, paper, toy_plastic, gold_plastic: smooth with faint noise
    tex = base_arr * (1.0 + 0.02 * value_noise(rng, shape, max(4.0, scale_px * 0.5), 2)[..., None])
    return np.clip(tex, 0, 1)


# surface finish per material: (specular strength, shininess)
FINISH: dict[str, tuple[float, float]] = {
    "wood": (0.06, 12), "metal": (0.45, 30), "cardboard": (0.0, 1), "cork": (0.0, 1), "fabric": (0.0, 1),
    "velvet": (0.02, 4), "wicker": (0.03, 6), "plastic": (0.22, 30), "clear_plastic": (0.35, 40),
    "silicone": (0.15, 18), "ceramic": (0.35, 45), "paper": (0.03, 6), "toy_plastic": (0.3, 30),
    "gold_plastic": (0.5, 25),
}


def hsv(h: float, s: float, v: float) -> Color:
    """RGB in [0, 1] of a hue (wrapped) and a saturation and value (clipped to [0, 1]). Python's
    min / max, not np.clip: a scalar np.clip costs ~10 us, and palettes call this per distractor."""
    r, g, b = colorsys.hsv_to_rgb(h % 1.0, min(max(float(s), 0.0), 1.0), min(max(float(v), 0.0), 1.0))
    return (r, g, b)


def material_color(rng: np.random.Generator, material: str) -> Color:
    """A random base colour that is plausible for the material."""
    u = rng.uniform
    table: dict[str, Color] = {
        "cardboard": hsv(u(0.07, 0.11), u(0.15, 0.45), u(0.62, 0.85)),
        "cork": hsv(u(0.07, 0.09), u(0.45, 0.6), u(0.55, 0.72)),
        "wood": hsv(u(0.06, 0.1), u(0.35, 0.6), u(0.5, 0.85)),
        "metal": hsv(u(0.55, 0.65), u(0.0, 0.08), u(0.55, 0.8)),
        "velvet": hsv(u(0.0, 1.0), u(0.4, 0.8), u(0.2, 0.45)),
        "fabric": hsv(u(0.0, 1.0), u(0.1, 0.5), u(0.4, 0.8)),
        "wicker": hsv(u(0.08, 0.11), u(0.4, 0.6), u(0.55, 0.75)),
        "ceramic": hsv(u(0.0, 1.0), u(0.0, 0.35), u(0.75, 0.97)),
        "paper": hsv(u(0.0, 1.0), u(0.3, 0.7), u(0.35, 0.8)),
        "silicone": hsv(u(0.0, 1.0), u(0.35, 0.7), u(0.55, 0.9)),
        "clear_plastic": hsv(u(0.45, 0.65), u(0.03, 0.15), u(0.85, 0.97)),
        "gold_plastic": hsv(u(0.1, 0.13), u(0.5, 0.7), u(0.7, 0.85)),
        "toy_plastic": hsv(float(rng.choice([0.0, 0.08, 0.15, 0.33, 0.6])), u(0.7, 0.9), u(0.7, 0.9)),
    }
    # generic plastic: white, grey, black or a pastel / bright colour
    if material in table:
        return table[material]
    kind = rng.integers(0, 4)
    if kind == 0:
        return hsv(0.0, 0.0, u(0.82, 0.95))
    if kind == 1:
        return hsv(0.0, 0.0, u(0.2, 0.35))
    return hsv(u(0.0, 1.0), u(0.25, 0.65), u(0.6, 0.92))


def jitter_color(rng: np.random.Generator, color: Color, amount: float = 0.05) -> Color:
    c = np.clip(np.asarray(color) * (1.0 + rng.uniform(-amount, amount, 3)), 0, 1)
    return (float(c[0]), float(c[1]), float(c[2]))


def as_list(color: Color) -> list[float]:
    """JSON-able rounded colour."""
    return [round(float(c), 4) for c in color]
