"""Helpers shared by the renderer families: canvas layout, filling, placement-object bodies, shadows."""
from __future__ import annotations

from typing import Any, Sequence

import cv2
import numpy as np

from datagen.render.draw import FINISH, apply_shading, material_albedo, shade
from datagen.render.scene import Scene, Slot, Sprite, make_shadow, paste_mask, shadow_clip_radius
from slotnet.imageio import dilate_mask

MARGIN = 0.07  # fraction of the long side kept free around the object (shadows, tilt)


def rand_int(rng: np.random.Generator, spec: Any, default: Sequence[int]) -> int:
    """An int from a [lo, hi] range (inclusive) or a fixed int."""
    spec = default if spec is None else spec
    if isinstance(spec, (list, tuple)):
        lo, hi = int(spec[0]), int(spec[-1])
        return int(rng.integers(lo, hi + 1))
    return int(spec)


def rand_float(rng: np.random.Generator, spec: Any, default: Sequence[float]) -> float:
    spec = default if spec is None else spec
    if isinstance(spec, (list, tuple)):
        return float(rng.uniform(float(spec[0]), float(spec[-1])))
    return float(spec)


def canvas_for(extent_w: float, extent_h: float, size: int) -> tuple[int, int, float, float, float]:
    """Canvas (H, W) with long side ``size`` for an object of extent (w, h) in model units, and the
    transform model -> px: (scale, offset_x, offset_y)."""
    margin = MARGIN * size
    scale = (size - 2 * margin) / max(extent_w, extent_h)
    width = size if extent_w >= extent_h else int(round(extent_w * scale + 2 * margin))
    height = size if extent_h > extent_w else int(round(extent_h * scale + 2 * margin))
    return height, width, scale, (width - extent_w * scale) / 2, (height - extent_h * scale) / 2


def choose_filled(rng: np.random.Generator, count: int) -> list[bool]:
    """Partly fill ``count`` slots: at least one filled and, when count >= 2, at least one empty."""
    if count <= 1:
        return [True] * count
    fraction = rng.uniform(0.3, 0.75)
    n_filled = int(np.clip(round(fraction * count), 1, count - 1))
    chosen = set(rng.choice(count, size=n_filled, replace=False).tolist())
    return [i in chosen for i in range(count)]


def body_contact_shadow(scene: Scene, coverage: np.ndarray, height_px: float, strength: float = 0.45) -> None:
    """The placement object's contact shadow on the (transparent) table, under everything."""
    dx, dy = scene.light.shadow_offset(height_px)
    shifted = cv2.warpAffine(coverage, np.float32([[1, 0, dx], [0, 1, dy]]), (scene.width, scene.height))
    blur = max(1.0, 0.012 * max(scene.shape))
    soft = cv2.GaussianBlur(np.maximum(shifted, cv2.GaussianBlur(coverage, (0, 0), blur * 0.5)), (0, 0), blur)
    scene.shadow(soft, strength)


def paint_body(
    scene: Scene,
    coverage: np.ndarray,
    material: str,
    color: tuple[float, float, float],
    height: np.ndarray,
    feature_px: float,
    occlusion: np.ndarray | None = None,
    albedo: np.ndarray | None = None,
) -> None:
    """Shade a placement-object body (full canvas): material texture x lighting of ``height``;
    ``occlusion`` (H, W) in [0, 1] darkens cavities (ambient occlusion)."""
    rng = scene.rng
    x, y, w, h = cv2.boundingRect((coverage > 0).astype(np.uint8))
    if w == 0 or h == 0:
        return
    # shade only the body's bounding box (the canvas around it is transparent anyway)
    box = (slice(max(0, y - 2), min(scene.height, y + h + 2)), slice(max(0, x - 2), min(scene.width, x + w + 2)))
    cov = coverage[box]
    if albedo is not None:
        albedo = albedo[box]
    else:
        albedo = scene.dr.body_albedo(material, color, cov.shape)
        if albedo is None:
            albedo = material_albedo(rng, material, color, cov.shape, feature_px)
    spec_amount, shininess = FINISH.get(material, (0.1, 20))
    factor, spec = shade(np.ascontiguousarray(height[box]), scene.light, spec_amount, shininess)
    if occlusion is not None:
        factor = factor * (1.0 - occlusion[box])
        spec = spec * (1.0 - occlusion[box])
    scene.paint(apply_shading(albedo, factor, spec), cov, box[0].start, box[1].start)


def soft_allowed(region: np.ndarray, radius: int) -> np.ndarray:
    """Float (h, w): 1 well inside ``region`` dilated by ``radius``, fading to 0 at its border."""
    grown = dilate_mask(region, radius).astype(np.float32)
    return cv2.GaussianBlur(grown, (0, 0), max(0.5, radius / 2.0)) * grown


def add_pick(
    scene: Scene, slot: Slot, name: str, sprite: Sprite, height_px: float, params: dict[str, Any], cast_shadow: bool = True
) -> None:
    """Add the pick object of ``slot`` with its own soft shadow, clipped near the object + slot."""
    sprite = Sprite(sprite.y0, sprite.x0, scene.dr.pick_color(sprite.color), sprite.alpha)
    shadow = None
    if cast_shadow:
        radius = shadow_clip_radius(scene)
        offset = float(min(height_px, 3.0 * radius))
        blur = max(0.8, radius * 0.6)
        # the shadow can only land within this window around the sprite: work there, not on the canvas
        reach = int(np.ceil(offset + 3 * blur + radius)) + 3
        h, w = sprite.alpha.shape
        y0, x0 = max(0, sprite.y0 - reach), max(0, sprite.x0 - reach)
        y1, x1 = min(scene.height, sprite.y0 + h + reach), min(scene.width, sprite.x0 + w + reach)
        window = Sprite(y0, x0, sprite.color[:0, :0], np.zeros((max(0, y1 - y0), max(0, x1 - x0)), np.float32))
        if window.alpha.size:
            obj = paste_mask(sprite, scene.height, scene.width, 0.05)[y0:y1, x0:x1]
            window.alpha = soft_allowed(obj | slot.region[y0:y1, x0:x1], radius)
        shadow = make_shadow(sprite, scene.light, offset, blur_px=blur, strength=0.5, allowed=window)
    scene.add_pick(slot, name, sprite, shadow, **params)
