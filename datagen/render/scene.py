"""Scene assembly of the procedural renderer: layers, compositing, oracle start images, tilt.

A family module draws a :class:`Scene`: the placement object into ``base`` (premultiplied colour +
alpha, full canvas), its slots (boolean region of each slot when empty), and one :class:`Pick` per
filled slot (the pick object's sprite and its own shadow). :func:`finalize` composites the END image
and, for every filled slot, the START image with exactly that pick (and its shadow) left out, from
the same layers, then applies the same mild perspective tilt to all of them. Start and end therefore
differ only where that object or its shadow was; the shadow is clipped to a few pixels around the
object and its slot so the difference stays inside the dilated union of the two masks.
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from datagen.render.draw import Light
from datagen.render.randomize import RenderRandomization, SceneRandomizer


@functools.lru_cache(maxsize=1)
def _untextured() -> RenderRandomization:
    """The default randomization with surface textures off (a scene built without a randomizer)."""
    return dataclasses.replace(RenderRandomization.from_config(None), texture_prob=0.0, pick_texture_prob=0.0)


@dataclass
class Sprite:
    """A straight (not premultiplied) RGBA patch at (y0, x0) of the scene canvas.

    color: (h, w, 3) float32 in [0, 1]; alpha: (h, w) float32 in [0, 1].
    """

    y0: int
    x0: int
    color: np.ndarray
    alpha: np.ndarray


@dataclass
class Pick:
    """The pick object of one filled slot, in z order within the scene."""

    slot_id: int
    name: str
    sprite: Sprite
    shadow: Sprite | None = None
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class Slot:
    """A slot of the placement object. ``region``: bool (H, W), the cavity / seat seen when empty."""

    slot_id: int
    region: np.ndarray
    filled: bool = False
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class RenderResult:
    """A rendered object-centric image. Arrays are (H, W[, 3]); dict keys are slot ids.

    ``end_image`` uint8 RGB, ``alpha`` float32 foreground alpha (placement object, contents and
    contact shadows). For each FILLED slot: ``start_images`` (uint8, that slot emptied),
    ``start_alphas`` (float32), ``object_masks`` (bool, visible pick object in END). For every slot,
    filled or not: ``slot_masks`` (bool). ``params`` is JSON-serialisable and records the draw.
    """

    end_image: np.ndarray
    alpha: np.ndarray
    start_images: dict[int, np.ndarray]
    start_alphas: dict[int, np.ndarray]
    slot_masks: dict[int, np.ndarray]
    object_masks: dict[int, np.ndarray]
    object_names: dict[int, str]
    params: dict[str, Any]
    # visible share of each slot region / each pick object (1.0: nothing in front of it)
    visible_fraction: dict[int, float] = field(default_factory=dict)


class Scene:
    """Canvas of (height, width) px with the placement object, its slots and the pick objects."""

    def __init__(self, height: int, width: int, light: Light, rng: np.random.Generator, dr: SceneRandomizer | None = None) -> None:
        self.height, self.width = int(height), int(width)
        self.light = light
        self.rng = rng
        # randomization draws (textures) come from their own stream; off when not given
        self.dr = dr if dr is not None else SceneRandomizer(_untextured(), rng)
        self.base_color = np.zeros((self.height, self.width, 3), np.float32)  # premultiplied
        self.base_alpha = np.zeros((self.height, self.width), np.float32)
        self.slots: list[Slot] = []
        self.picks: list[Pick] = []
        self.params: dict[str, Any] = {}

    @property
    def shape(self) -> tuple[int, int]:
        return self.height, self.width

    def paint(self, color: np.ndarray, alpha: np.ndarray, y0: int = 0, x0: int = 0) -> None:
        """Composite a straight RGBA patch (or a full-canvas layer) over the placement object."""
        color = np.broadcast_to(color, alpha.shape + (3,))
        _over(self.base_color, self.base_alpha, trim(Sprite(y0, x0, color, alpha)))

    def shadow(self, alpha: np.ndarray, strength: float, y0: int = 0, x0: int = 0) -> None:
        """Darken the base with a shadow coverage (black at ``strength``)."""
        black = np.broadcast_to(np.zeros(3, np.float32), alpha.shape + (3,))
        _over(self.base_color, self.base_alpha, trim(Sprite(y0, x0, black, alpha * strength)))

    def add_slot(self, region: np.ndarray, **params: Any) -> Slot:
        slot = Slot(len(self.slots), region.astype(bool), False, params)
        self.slots.append(slot)
        return slot

    def add_pick(self, slot: Slot, name: str, sprite: Sprite, shadow: Sprite | None, **params: Any) -> None:
        slot.filled = True
        self.picks.append(Pick(slot.slot_id, name, trim(sprite), trim(shadow) if shadow is not None else None, params))


def trim(sprite: Sprite) -> Sprite:
    """The sprite cropped to where its alpha is non-zero (compositing cost follows the content)."""
    x, y, w, h = cv2.boundingRect((sprite.alpha > 0).astype(np.uint8))
    if w == 0 or h == 0:
        return Sprite(sprite.y0, sprite.x0, sprite.color[:0, :0], sprite.alpha[:0, :0])
    return Sprite(sprite.y0 + y, sprite.x0 + x, sprite.color[y:y + h, x:x + w], sprite.alpha[y:y + h, x:x + w])


def sprite_box(sprite: Sprite) -> tuple[int, int, int, int]:
    """(y0, y1, x0, x1) of a sprite in scene coordinates (may exceed the canvas)."""
    return sprite.y0, sprite.y0 + sprite.alpha.shape[0], sprite.x0, sprite.x0 + sprite.alpha.shape[1]


def _clip_box(sprite: Sprite, height: int, width: int) -> tuple[int, int, int, int, int, int] | None:
    """Canvas box (ya, yb, xa, xb) of a sprite and its patch offsets, or None when off canvas."""
    h, w = sprite.alpha.shape
    ya, xa = max(sprite.y0, 0), max(sprite.x0, 0)
    yb, xb = min(sprite.y0 + h, height), min(sprite.x0 + w, width)
    if ya >= yb or xa >= xb:
        return None
    return ya, yb, xa, xb, ya - sprite.y0, xa - sprite.x0


def _over(color: np.ndarray, alpha: np.ndarray, sprite: Sprite) -> None:
    """In place: premultiplied (color, alpha) = sprite OVER (color, alpha)."""
    box = _clip_box(sprite, alpha.shape[0], alpha.shape[1])
    if box is None:
        return
    ya, yb, xa, xb, py, px = box
    a = sprite.alpha[py:py + yb - ya, px:px + xb - xa]
    c = sprite.color[py:py + yb - ya, px:px + xb - xa]
    keep = 1.0 - a
    color[ya:yb, xa:xb] = c * a[..., None] + color[ya:yb, xa:xb] * keep[..., None]
    alpha[ya:yb, xa:xb] = a + alpha[ya:yb, xa:xb] * keep


def paste_mask(sprite: Sprite, height: int, width: int, threshold: float = 0.5) -> np.ndarray:
    """Full-canvas bool mask of ``sprite.alpha >= threshold``."""
    mask = np.zeros((height, width), bool)
    box = _clip_box(sprite, height, width)
    if box is not None:
        ya, yb, xa, xb, py, px = box
        mask[ya:yb, xa:xb] = sprite.alpha[py:py + yb - ya, px:px + xb - xa] >= threshold
    return mask


def make_shadow(sprite: Sprite, light: Light, height_px: float, blur_px: float, strength: float, allowed: Sprite) -> Sprite:
    """The object's own cast shadow: its silhouette offset away from the light, blurred, and clipped
    to ``allowed`` (a coverage window at (y0, x0): the dilated object + slot) so that removing the
    object changes nothing beyond it."""
    dx, dy = light.shadow_offset(height_px)
    pad = int(np.ceil(abs(dx) + abs(dy) + 3 * blur_px)) + 2
    h, w = sprite.alpha.shape
    shift = np.float32([[1, 0, pad + dx], [0, 1, pad + dy]])
    canvas = cv2.warpAffine(sprite.alpha, shift, (w + 2 * pad, h + 2 * pad), flags=cv2.INTER_LINEAR)
    if blur_px > 0:
        canvas = cv2.GaussianBlur(canvas, (0, 0), blur_px)
    out = Sprite(sprite.y0 - pad, sprite.x0 - pad, np.zeros(canvas.shape + (3,), np.float32), canvas * strength)
    # the allowed window, pasted at the shadow's position (zero outside the window)
    clip = np.zeros_like(canvas)
    ah, aw = allowed.alpha.shape
    ya, xa = max(out.y0, allowed.y0), max(out.x0, allowed.x0)
    yb, xb = min(out.y0 + canvas.shape[0], allowed.y0 + ah), min(out.x0 + canvas.shape[1], allowed.x0 + aw)
    if ya < yb and xa < xb:
        clip[ya - out.y0 : yb - out.y0, xa - out.x0 : xb - out.x0] = allowed.alpha[
            ya - allowed.y0 : yb - allowed.y0, xa - allowed.x0 : xb - allowed.x0
        ]
    out.alpha = out.alpha * clip
    return out


def shadow_clip_radius(scene: Scene) -> int:
    """How far (px) a pick object's shadow may reach beyond its object and slot masks."""
    return max(2, int(round(0.01 * max(scene.height, scene.width))))


def _compose(scene: Scene, skip_slot: int | None, box: tuple[int, int, int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Premultiplied (colour, alpha) of the scene without ``skip_slot``'s pick, over the whole
    canvas or only inside ``box`` = (y0, y1, x0, x1) (then arrays of the box's size)."""
    y0, y1, x0, x1 = box if box is not None else (0, scene.height, 0, scene.width)
    color, alpha = scene.base_color[y0:y1, x0:x1].copy(), scene.base_alpha[y0:y1, x0:x1].copy()
    for pick in scene.picks:
        if pick.slot_id == skip_slot:
            continue
        for sprite in (pick.shadow, pick.sprite):
            if sprite is not None:
                _over(color, alpha, Sprite(sprite.y0 - y0, sprite.x0 - x0, sprite.color, sprite.alpha))
    return color, alpha


def tilt_homography(height: int, width: int, keystone: float, squash: float, skew: float) -> np.ndarray:
    """3x3 homography of a mild camera tilt: the far (top) edge narrower by ``keystone`` (fraction of
    the width), the image squashed vertically by ``squash`` and sheared by ``skew`` (fractions)."""
    src = np.float32([[0, 0], [width, 0], [width, height], [0, height]])
    inset = keystone * width / 2
    top = squash * height
    shear = skew * width
    dst = np.float32([[inset + shear, top], [width - inset + shear, top], [width, height], [0, height]])
    return cv2.getPerspectiveTransform(src, dst)


def _to_uint8(color: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Un-premultiply to straight RGB uint8 (saturating); fully transparent pixels become black."""
    inverse = np.where(alpha > 1.0 / 512, 1.0 / np.maximum(alpha, 1e-6), 0.0).astype(np.float32)
    return cv2.convertScaleAbs(color * inverse[..., None], alpha=255.0)


def finalize(scene: Scene, homography: np.ndarray | None) -> RenderResult:
    """Composite END and the oracle START of every filled slot, warp them all by ``homography``."""
    H, W = scene.shape
    filled = [p.slot_id for p in scene.picks]
    solid = [paste_mask(p.sprite, H, W) for p in scene.picks]

    def warp_pm(color: np.ndarray, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if homography is None:
            return color, alpha
        c = cv2.warpPerspective(color, homography, (W, H), flags=cv2.INTER_LINEAR, borderValue=0)
        a = cv2.warpPerspective(alpha, homography, (W, H), flags=cv2.INTER_LINEAR, borderValue=0)
        return c, np.clip(a, 0.0, 1.0)

    def cut(color: np.ndarray, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # blur tails below 1/255 are invisible: make the table exactly transparent there
        faint = alpha < 1.0 / 255
        alpha[faint] = 0.0
        color[faint] = 0.0
        return color, alpha

    def warp_mask(mask: np.ndarray) -> np.ndarray:
        if homography is None:
            return mask
        return cv2.warpPerspective(mask.astype(np.uint8), homography, (W, H), flags=cv2.INTER_NEAREST) > 0

    flat_c, flat_a = _compose(scene, None)
    end_c, end_a = cut(*warp_pm(flat_c, flat_a))
    # later_union[i]: what the picks drawn after pick i cover (they hide part of it)
    later_union = [np.zeros((H, W), bool) for _ in solid]
    running = np.zeros((H, W), bool)
    for index in range(len(solid) - 1, -1, -1):
        later_union[index] = running.copy()
        running |= solid[index]
    # how many picks cover each pixel: the slots' "seen when empty" regions exclude the others
    cover_count = np.zeros((H, W), np.uint8)
    own: dict[int, np.ndarray] = {}
    for pick, mask in zip(scene.picks, solid, strict=True):
        cover_count += mask
        own[pick.slot_id] = own[pick.slot_id] | mask if pick.slot_id in own else mask
    start_images: dict[int, np.ndarray] = {}
    start_alphas: dict[int, np.ndarray] = {}
    object_masks: dict[int, np.ndarray] = {}
    object_names: dict[int, str] = {}
    visible_fraction: dict[int, float] = {}
    for index, pick in enumerate(scene.picks):
        # only the pick's own box (object + shadow) changes: recomposite just that part
        boxes = [sprite_box(s_) for s_ in (pick.sprite, pick.shadow) if s_ is not None]
        y0, x0 = max(0, min(b[0] for b in boxes)), max(0, min(b[2] for b in boxes))
        y1, x1 = min(H, max(b[1] for b in boxes)), min(W, max(b[3] for b in boxes))
        c, a = flat_c.copy(), flat_a.copy()
        if y0 < y1 and x0 < x1:
            c[y0:y1, x0:x1], a[y0:y1, x0:x1] = _compose(scene, pick.slot_id, (y0, y1, x0, x1))
        c, a = cut(*warp_pm(c, a))
        start_images[pick.slot_id] = _to_uint8(c, a)
        start_alphas[pick.slot_id] = a
        visible = solid[index] & ~later_union[index]
        object_masks[pick.slot_id] = warp_mask(visible)
        visible_fraction[pick.slot_id] = float(visible.sum()) / max(1, int(solid[index].sum()))
        object_names[pick.slot_id] = pick.name
    slot_masks: dict[int, np.ndarray] = {}
    for slot in scene.slots:
        mine = own.get(slot.slot_id)
        others = cover_count > (mine.astype(np.uint8) if mine is not None else 0)
        # the slot as seen when empty: the other slots' objects may still hide part of it
        seen = slot.region & ~others
        slot_masks[slot.slot_id] = warp_mask(seen)
        share = float(seen.sum()) / max(1, int(slot.region.sum()))
        visible_fraction[slot.slot_id] = min(visible_fraction.get(slot.slot_id, 1.0), share)
    params = dict(scene.params)
    params["slots"] = [
        {"slot_id": s.slot_id, "filled": s.slot_id in filled, **s.params} for s in scene.slots
    ]
    params["picks"] = [{"slot_id": p.slot_id, "object": p.name, **p.params} for p in scene.picks]
    return RenderResult(
        _to_uint8(end_c, end_a), end_a, start_images, start_alphas, slot_masks, object_masks, object_names, params, visible_fraction
    )
