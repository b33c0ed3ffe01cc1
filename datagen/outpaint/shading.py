"""Shading of the procedural backgrounds' distractors: a shaded fill and a soft cast shadow through a
uint8 mask, each computed over the mask's box only (beyond it the result would be the region's own)."""
from __future__ import annotations

import math

import cv2
import numpy as np

from datagen.canvas.camera import defocus, defocus_factor
from datagen.canvas.geometry import blend
from slotnet.imageio import padded_box


def tinted(grey: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """(h, w) float32 ``grey`` times an RGB colour -> (h, w, 3) float32: the same floats as
    ``cv2.transform(grey, rgb.reshape(3, 1))`` (each is one float32 product), in three scalar
    multiplies and a merge: cv2's one-to-three-channel transform has no fast path and is 8x slower."""
    r, g, b = (np.float32(c) for c in np.asarray(rgb, np.float32).reshape(3))
    return cv2.merge([grey * r, grey * g, grey * b])


def shade_fill(region: np.ndarray, mask: np.ndarray, rgb: np.ndarray, profile: str, light_dir: float) -> None:
    """Paint ``rgb`` (a colour or an albedo map of the region) through the uint8 ``mask``, shaded
    as a dome / bevel lit from ``light_dir`` (or flat). Only the shape's box (plus a 2 px empty
    ring: distances and slopes there are those of the whole region) is computed."""
    box = padded_box(mask, 2)
    if box is None:
        return
    region, sub_u8 = region[box], mask[box]
    sub = sub_u8.astype(np.float32) * np.float32(1 / 255)
    rgb = rgb[box] if rgb.ndim == 3 else rgb
    if profile != "flat":
        inside = cv2.threshold(sub_u8, 127, 1, cv2.THRESH_BINARY)[1]  # sub > 0.5
        dist = cv2.distanceTransform(inside, cv2.DIST_L2, 3)
        edge = max(1.0, float(dist.max()) * (1.0 if profile == "dome" else 0.25))
        t = np.minimum(dist * np.float32(1 / edge), 1)
        t = np.sqrt(t * (2 - t))  # rounded edge
        # lit = 0.85 + 0.15 t - 0.6 edge (light . grad t): the outward normal is -grad(t), the light
        # comes from (cos a, sin a); the constants ride on the Sobel scales
        lit = cv2.Sobel(t, cv2.CV_32F, 1, 0, ksize=3, scale=-0.075 * edge * math.cos(light_dir))
        lit += cv2.Sobel(t, cv2.CV_32F, 0, 1, ksize=3, scale=-0.075 * edge * math.sin(light_dir))
        lit += 0.15 * t + 0.85
        np.clip(lit, 0.55, 1.25, out=lit)
        if rgb.ndim == 3:  # an albedo map
            rgb_map = cv2.multiply(np.ascontiguousarray(rgb), cv2.merge([lit, lit, lit]))
        else:
            rgb_map = tinted(lit, rgb)
    else:
        rgb_map = np.ascontiguousarray(rgb) if rgb.ndim == 3 else np.full(region.shape, rgb, np.float32)
    region[...] = blend(rgb_map, region, sub)


def soft_shadow(region: np.ndarray, mask: np.ndarray, sigma: float) -> None:
    """Darken ``region`` under the Gaussian-blurred uint8 ``mask`` (up to 40 %), computed only over
    the mask's box grown past the blur's reach (beyond it the blur of an empty mask is 0); a wide
    blur runs on a 2x or 4x smaller grid (the box edge-padded to a multiple of 4 for it)."""
    box = padded_box(mask, int(4 * sigma) + 3)
    if box is None:
        return
    sub = mask[box]
    h, w = sub.shape
    padded = cv2.copyMakeBorder(sub, 0, -h % 4, 0, -w % 4, cv2.BORDER_REPLICATE)
    shade = defocus(padded, sigma, defocus_factor(sigma, padded.shape))[:h, :w].astype(np.float32)
    shade *= np.float32(-0.4 / 255)
    shade += 1.0
    region[box] = cv2.multiply(np.ascontiguousarray(region[box]), cv2.merge([shade, shade, shade]))
