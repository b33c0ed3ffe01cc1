"""Shading of the procedural backgrounds' distractors: a shaded fill and a soft cast shadow through a
uint8 mask, each computed over the mask's box only (beyond it the result would be the region's own)."""
from __future__ import annotations

import math

import cv2
import numpy as np

from datagen.canvas.camera import defocus, defocus_factor


def _shape_box(mask: np.ndarray, pad: int) -> tuple[slice, slice] | None:
    """The bounding box of ``mask``'s non-zero pixels grown by ``pad`` px (clipped), or None."""
    x, y, w, h = cv2.boundingRect(mask)
    if not w or not h:
        return None
    return slice(max(0, y - pad), min(mask.shape[0], y + h + pad)), slice(max(0, x - pad), min(mask.shape[1], x + w + pad))


def shade_fill(region: np.ndarray, mask: np.ndarray, rgb: np.ndarray, profile: str, light_dir: float) -> None:
    """Paint ``rgb`` (a colour or an albedo map of the region) through the uint8 ``mask``, shaded
    as a dome / bevel lit from ``light_dir`` (or flat). Only the shape's box (plus a 2 px empty
    ring: distances and slopes there are those of the whole region) is computed."""
    box = _shape_box(mask, 2)
    if box is None:
        return
    region, sub = region[box], mask[box].astype(np.float32) / 255.0
    rgb = rgb[box] if rgb.ndim == 3 else rgb
    if profile != "flat":
        dist = cv2.distanceTransform((sub > 0.5).astype(np.uint8), cv2.DIST_L2, 3).astype(np.float32)
        edge = max(1.0, float(dist.max()) * (1.0 if profile == "dome" else 0.25))
        t = np.clip(dist / edge, 0, 1)
        t = np.sqrt(t * (2 - t))  # rounded edge
        gx = cv2.Sobel(t, cv2.CV_32F, 1, 0, ksize=3) * 0.125
        gy = cv2.Sobel(t, cv2.CV_32F, 0, 1, ksize=3) * 0.125
        # the outward normal is -grad(t); the light comes from (cos a, sin a)
        lit = 0.85 + 0.15 * t - 0.6 * edge * (math.cos(light_dir) * gx + math.sin(light_dir) * gy)
        rgb_map = rgb * np.clip(lit, 0.55, 1.25)[..., None]
    else:
        rgb_map = np.broadcast_to(rgb, sub.shape + (3,))
    region[...] = rgb_map * sub[..., None] + region * (1 - sub[..., None])


def soft_shadow(region: np.ndarray, mask: np.ndarray, sigma: float) -> None:
    """Darken ``region`` under the Gaussian-blurred uint8 ``mask`` (up to 40 %), computed only over
    the mask's box grown past the blur's reach (beyond it the blur of an empty mask is 0); a wide
    blur runs on a 2x or 4x smaller grid (the box edge-padded to a multiple of 4 for it)."""
    box = _shape_box(mask, int(4 * sigma) + 3)
    if box is None:
        return
    sub = mask[box]
    h, w = sub.shape
    padded = cv2.copyMakeBorder(sub, 0, -h % 4, 0, -w % 4, cv2.BORDER_REPLICATE)
    soft = defocus(padded, sigma, defocus_factor(sigma, padded.shape))[:h, :w].astype(np.float32) / 255.0
    region[box] *= (1.0 - 0.4 * soft)[..., None]
