"""Domain randomization of the procedural renderer: camera perspective, surface textures, highlights.

    settings = RenderRandomization.from_config(cfg)      # the ``source.*`` keys of datagen/defaults.yaml
    result = render_task(spec, size, seed, settings)

Every random choice here comes from its own stream, ``np.random.default_rng([seed, DR_STREAM])``, so
the scene layout drawn by the family modules does not depend on how many randomization draws ran.

The camera: the object-centric scene is drawn from straight above (top views) or from the front
(front views). :func:`camera_homography` turns that into the view of a camera rotated by ``tilt_deg``
about its optical centre (``K R K^-1``, exact for any scene seen from one point) with focal length
``focal`` x the long side, scaled and centred back into the same canvas. :func:`datagen.render.scene.finalize`
applies that ONE 3x3 matrix to every layer: colour and alpha bilinear, every slot and object mask
nearest, so the masks stay exact.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import cv2
import numpy as np

from datagen.defaults import config_section
from datagen.render.textures import random_texture
from slotnet.sections import build_section, setting

DR_STREAM = 0xD2  # second entropy word of the randomization stream (the layout stream is the bare seed)


@dataclass(frozen=True)
class RenderRandomization:
    """The ``source.*`` keys of the renderer's randomization (defaults: datagen/defaults.yaml only)."""

    perspective_deg: float = setting(lo=0.0, hi=60.0)  # camera tilt off the drawn view, uniform in [0, r]
    focal: tuple[float, float] = setting(lo=0.2, hi=20.0, pair=True)  # focal length range, x the render's long side
    texture_prob: float = setting(lo=0.0, hi=1.0)  # placement-object surfaces with a photo-statistics texture
    pick_texture_prob: float = setting(lo=0.0, hi=1.0)  # pick objects with a texture / print overlay
    specular_gain: tuple[float, float] = setting(lo=0.0, hi=10.0, pair=True)  # multiplier of every material's highlight

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any] | None) -> "RenderRandomization":
        """From a datagen config (its ``source`` section over the defaults' one; ``None``: the defaults);
        one-line :class:`UserError` naming the key on a bad value."""
        return build_section(cls, config_section(cfg, "source"), "source")


def camera_homography(height: int, width: int, tilt_deg: float, azimuth_deg: float, focal: float) -> np.ndarray:
    """3x3 homography: the drawn image as seen by the camera rotated by ``tilt_deg`` about the image-plane
    axis at ``azimuth_deg`` (0: the x axis; positive tilt brings the bottom edge closer, the top
    edge recedes), focal length ``focal`` x the long side, then scaled (never up) and centred so the
    whole canvas stays inside (height, width)."""
    f = float(focal) * max(height, width)
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    k = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    phi = np.deg2rad(azimuth_deg)
    axis = np.array([np.cos(phi), np.sin(phi), 0.0]) * -np.deg2rad(tilt_deg)
    rot, _ = cv2.Rodrigues(axis)
    h = k @ rot @ np.linalg.inv(k)
    corners = np.array([[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5], [-0.5, height - 0.5]])
    warped = cv2.perspectiveTransform(corners[None].astype(np.float64), h)[0]
    lo, hi = warped.min(axis=0), warped.max(axis=0)
    scale = min(1.0, width / max(hi[0] - lo[0], 1e-6), height / max(hi[1] - lo[1], 1e-6))
    centre = (lo + hi) / 2.0
    fit = np.array([[scale, 0.0, cx - scale * centre[0]], [0.0, scale, cy - scale * centre[1]], [0.0, 0.0, 1.0]])
    out = fit @ h
    return out / out[2, 2]


class SceneRandomizer:
    """Per-render randomization draws (surface textures, pick overlays) from the DR stream."""

    def __init__(self, settings: RenderRandomization, rng: np.random.Generator) -> None:
        self.settings = settings
        self.rng = rng
        self.record: dict[str, Any] = {"body_textures": [], "pick_textures": []}

    def body_albedo(self, material: str, color: tuple[float, float, float], shape: tuple[int, int]) -> np.ndarray | None:
        """A textured albedo (h, w, 3) for a placement-object surface, or None (use the material's)."""
        rng = self.rng
        if self.settings.texture_prob <= 0 or rng.random() >= self.settings.texture_prob:
            return None
        tex, info = random_texture(rng, shape)
        if rng.random() < 0.4:  # keep the material's colour, take the texture's structure
            lum = tex.mean(axis=2, keepdims=True)
            tex = np.clip(np.asarray(color, np.float32) * lum / max(float(lum.mean()), 1e-3), 0, 1)
            info["tinted"] = True
        self.record["body_textures"].append({"material": material, **info})
        return tex.astype(np.float32, copy=False)

    def pick_color(self, color: np.ndarray) -> np.ndarray:
        """The shaded colour (h, w, 3) of a pick sprite, sometimes modulated by a texture or print."""
        rng = self.rng
        if self.settings.pick_texture_prob <= 0 or rng.random() >= self.settings.pick_texture_prob or color.size == 0:
            return color
        tex, info = random_texture(rng, color.shape[:2])
        amount = float(rng.uniform(0.3, 0.9))
        # keep the sprite's shading (its luminance) and take the texture's colour
        shading = color.mean(axis=2, keepdims=True) / max(float(color.mean()), 1e-3)
        out = color * (1 - amount) + np.clip(tex * shading, 0, 1) * amount
        self.record["pick_textures"].append({"amount": round(amount, 4), **info})
        return out.astype(np.float32)
