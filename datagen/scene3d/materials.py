"""Materials (albedo: a colour or a procedural texture in metres) and lighting (one directional light,
ambient, white balance, exposure).

Textures come from :func:`datagen.render.textures.random_texture` (procedural; no photographs). A
textured material looks its texture up at ``(uv - origin_m) / texel_m`` (nearest texel, mirrored repeat past its
edges); each face is offset in the texture so that faces differ. A mirrored repeat in both directions is symmetric
under a half turn about every corner where two folds meet, so the table's texture is drawn large enough to cover
the table that the cameras see without a fold (:func:`datagen.scene3d.layout.table_material`). A weakly textured
material is its colour times a faint grain: near uniform, with no marks for any matcher.
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

from datagen.render.textures import random_texture

FACE_OFFSET_TEXELS = 97
SHININESS_SQUARINGS = 5  # Blinn-Phong exponent 2^5 = 32, by repeated squaring (a float pow is slow)
PLASTIC_GLOSS = 0.25  # moulded plastic, painted surfaces
PRINT_GLOSS = 0.08  # paper, print, wood
SKIN_GLOSS = 0.06
GRAIN_TEXELS = 64


@dataclass
class Material:
    """``texture``: (h, w, 3) float32 albedo in [0, 1], or None for ``color`` (3,) times a faint ``grain``;
    ``gloss``: strength of the specular highlight (Blinn-Phong, exponent 32)."""

    color: np.ndarray
    texture: np.ndarray | None
    texel_m: float
    grain: float = 0.0
    gloss: float = 0.0
    origin_m: float = 0.0  # the texture coordinate (both axes, metres) of the first texel's corner

    def albedo(self, uv: np.ndarray, face: np.ndarray) -> np.ndarray:
        """Albedo (n, 3) float32 at texture coordinates ``uv`` (n, 2) metres on faces ``face`` (n,)."""
        if self.texture is None and self.grain <= 0:
            return np.broadcast_to(self.color.astype(np.float32), (len(uv), 3))
        iu = np.floor((uv[:, 0] - self.origin_m) / self.texel_m).astype(np.int64) + FACE_OFFSET_TEXELS * face
        iv = np.floor((uv[:, 1] - self.origin_m) / self.texel_m).astype(np.int64) + 31 * face
        if self.texture is not None:
            h, w = self.texture.shape[:2]
            return self.texture[_mirror(iv, h), _mirror(iu, w)]
        grain = _GRAIN[(iv % GRAIN_TEXELS), (iu % GRAIN_TEXELS)]
        return (self.color[None, :] * (1.0 + self.grain * grain[:, None])).astype(np.float32)


def _mirror(index: np.ndarray, size: int) -> np.ndarray:
    """Mirrored repeat (0..n-1, n-1..0, ...): a texture tiles without seams."""
    folded = index % (2 * size)
    return np.where(folded < size, folded, 2 * size - 1 - folded)


_GRAIN = np.random.default_rng(20261218).standard_normal((GRAIN_TEXELS, GRAIN_TEXELS)).astype(np.float32)


@dataclass(frozen=True)
class Lighting:
    """``direction``: unit vector toward the light (world); ``color`` its RGB intensity; ``ambient`` the
    fraction of light that reaches shadowed and back-facing surfaces; ``gains`` the camera's per-channel
    white balance times exposure."""

    direction: np.ndarray
    color: np.ndarray
    ambient: float
    gains: np.ndarray

    def shade(self, albedo: np.ndarray, normals: np.ndarray, lit: np.ndarray, highlight: np.ndarray) -> np.ndarray:
        """Lambert + ambient + a specular ``highlight`` (n,): albedo (n, 3), unit normals (n, 3), lit (n,) in
        [0, 1] (1 = not in shadow)."""
        d = self.direction.astype(np.float32)
        n = normals.astype(np.float32)
        lambert = n[:, 0] * d[0] + n[:, 1] * d[1] + n[:, 2] * d[2]
        np.clip(lambert, 0.0, 1.0, out=lambert)
        factor = np.float32(self.ambient) + np.float32(1.0 - self.ambient) * lambert * lit
        out = albedo * factor[:, None]
        out += (highlight * lit)[:, None]
        out *= (self.color * self.gains).astype(np.float32)
        return out

    def highlight(self, normals: np.ndarray, to_camera: np.ndarray, gloss: np.ndarray) -> np.ndarray:
        """Blinn-Phong ``gloss * max(0, n.h)^32`` (n,) float32, ``to_camera`` unit vectors (n, 3)."""
        half = (to_camera + self.direction).astype(np.float32)
        half /= np.sqrt((half * half).sum(axis=1, keepdims=True))
        cosine = np.clip((normals * half).sum(axis=1), 0.0, 1.0)
        for _ in range(SHININESS_SQUARINGS):
            cosine *= cosine
        return gloss * cosine


def hsv_color(h: float, s: float, v: float) -> np.ndarray:
    return np.array(colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1))))


def plain_material(rng: np.random.Generator, saturated: bool | None = None, grain: float | None = None) -> Material:
    """A near uniform colour (plastic, painted wood, cardboard)."""
    saturated = bool(rng.random() < 0.5) if saturated is None else saturated
    s = float(rng.uniform(0.45, 0.9)) if saturated else float(rng.uniform(0.0, 0.3))
    color = hsv_color(float(rng.uniform(0, 1)), s, float(rng.uniform(0.3, 0.9)))
    return Material(color, None, 0.001, float(rng.uniform(0.005, 0.03)) if grain is None else grain, PLASTIC_GLOSS)


def textured_material(rng: np.random.Generator, kinds: tuple[str, ...], side_px: int, texel_m: float) -> Material:
    texture, _ = random_texture(rng, (side_px, side_px), kinds=kinds)
    return Material(texture.mean(axis=(0, 1)), texture, texel_m, 0.0, PRINT_GLOSS)


def skin_material(rng: np.random.Generator) -> Material:
    color = hsv_color(float(rng.uniform(0.02, 0.08)), float(rng.uniform(0.25, 0.6)), float(rng.uniform(0.35, 0.95)))
    return Material(color, None, 0.002, 0.02, SKIN_GLOSS)


def random_lighting(rng: np.random.Generator, warmth: float, exposure: float) -> Lighting:
    """A light 30-80 deg above the table at any azimuth; ``warmth`` shifts red against blue (white balance)."""
    azimuth = float(rng.uniform(0, 2 * np.pi))
    elevation = float(np.deg2rad(rng.uniform(30, 80)))
    direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    tint = np.array([1.0 + 0.5 * warmth, 1.0, 1.0 - 0.5 * warmth]) * float(rng.uniform(0.9, 1.1))
    gains = np.array([1.0 - 0.3 * warmth, 1.0, 1.0 + 0.3 * warmth]) * exposure * rng.uniform(0.97, 1.03, 3)
    return Lighting(direction, tint, float(rng.uniform(0.3, 0.55)), gains)


def perturbed_lighting(rng: np.random.Generator, lighting: Lighting, turn_deg: float, exposure: float, warmth: float) -> Lighting:
    """The same light moved by up to ``turn_deg``, exposure scaled by up to ``1 +- exposure``, white balance
    shifted by up to ``warmth`` (a cloud, a lamp, auto exposure between two frames)."""
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    angle = np.deg2rad(rng.uniform(-turn_deg, turn_deg))
    d = lighting.direction
    turned = d * np.cos(angle) + np.cross(axis, d) * np.sin(angle) + axis * (axis @ d) * (1 - np.cos(angle))
    turned[2] = max(turned[2], 0.3)
    shift = float(rng.uniform(-warmth, warmth))
    gains = lighting.gains * np.array([1.0 - 0.3 * shift, 1.0, 1.0 + 0.3 * shift]) * float(rng.uniform(1 - exposure, 1 + exposure))
    return Lighting(turned / np.linalg.norm(turned), lighting.color, lighting.ambient, gains)
