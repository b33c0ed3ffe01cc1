"""Pick objects of the procedural renderer, drawn as shaded sprites; :data:`KINDS` is the one table
of what each kind can be drawn as.

``draw_top(kind, ...)`` draws an object seen from above (eggs in a carton, mugs on coasters,
utensils in an organizer); ``draw_upright(kind, ...)`` draws an object standing up, seen from the
front (bread in a toaster, books in a holder, pens in a cup). Each returns the sprite, the object's
height above its support in px (for the cast shadow; top views) and its JSON-able parameters.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any, Callable

import numpy as np

from datagen.render.draw import Light
from datagen.render.objects.boxes import draw_flat_box
from datagen.render.objects.long import draw_battery, draw_glove, draw_pen, draw_tool, draw_tube, draw_utensil
from datagen.render.objects.patch import Patch, axis_frame
from datagen.render.objects.produce import (
    draw_chocolate,
    draw_egg,
    draw_food,
    draw_fruit,
    draw_ice_cube,
    draw_muffin,
    draw_pepper,
)
from datagen.render.objects.small import draw_bead, draw_capsule, draw_coin, draw_jewelry, draw_key, draw_pill
from datagen.render.objects.upright import upright_book, upright_bread, upright_pen, upright_stems, upright_utensil
from datagen.render.objects.vessels import draw_bottle, draw_can, draw_candle, draw_cup_like, draw_cylinder, draw_lipstick
from datagen.render.scene import Sprite

TopDrawer = Callable[..., dict[str, Any]]  # (patch, cx, cy, length, width, angle, rng, **style) -> params
UprightDrawer = Callable[..., dict[str, Any]]  # (patch, rng, base_x, base_y, height, width, lean, up, kind) -> params


@dataclass(frozen=True)
class ObjectKind:
    """How one kind of pick object is drawn."""

    top: TopDrawer | None  # seen from above; None: only upright
    upright: UprightDrawer | None = None  # standing, seen from the front; None: only from above
    height: float = 0.25  # height above the support / the smaller footprint side (cast-shadow length)
    side: bool = False  # shows its side below its top when seen obliquely (``rise``)
    long: bool = False  # drawn along its long axis (placed lengthwise in a slot)


KINDS: dict[str, ObjectKind] = {
    "egg": ObjectKind(draw_egg, height=0.6),
    "fruit": ObjectKind(draw_fruit, height=0.5),
    "tangerine": ObjectKind(partial(draw_fruit, variety="tangerine")),
    "peach": ObjectKind(partial(draw_fruit, variety="peach")),
    "pepper": ObjectKind(draw_pepper),
    "muffin": ObjectKind(draw_muffin, height=0.5),
    "bead": ObjectKind(draw_bead),
    "coin": ObjectKind(draw_coin),
    "pill": ObjectKind(draw_pill),
    "capsule": ObjectKind(draw_capsule),
    "ice_cube": ObjectKind(draw_ice_cube),
    "chocolate": ObjectKind(draw_chocolate),
    "bottle": ObjectKind(draw_bottle, height=1.0),
    "can": ObjectKind(draw_can, height=0.8, side=True),
    "cup": ObjectKind(partial(draw_cup_like, kind="cup"), height=0.8, side=True),
    "mug": ObjectKind(partial(draw_cup_like, kind="mug"), height=0.8, side=True),
    "glass": ObjectKind(partial(draw_cup_like, kind="glass"), height=0.9, side=True),
    "candle": ObjectKind(draw_candle, height=0.3),
    "cylinder": ObjectKind(draw_cylinder),
    "peg": ObjectKind(partial(draw_cylinder, wood=True)),
    "lipstick": ObjectKind(draw_lipstick, long=True),
    "jewelry": ObjectKind(draw_jewelry),
    "battery": ObjectKind(draw_battery, long=True),
    "pen": ObjectKind(draw_pen, upright=upright_pen, long=True),
    "tube": ObjectKind(draw_tube, long=True),
    "utensil": ObjectKind(draw_utensil, upright=upright_utensil, long=True),
    "tool": ObjectKind(draw_tool, long=True),
    "glove": ObjectKind(draw_glove, long=True),
    "key": ObjectKind(draw_key),
    **{kind: ObjectKind(partial(draw_flat_box, kind=kind)) for kind in ("cards", "notepad", "block", "toy_car", "wood", "box")},
    "food": ObjectKind(draw_food),
    "bread": ObjectKind(None, upright=upright_bread),
    "book": ObjectKind(None, upright=upright_book),
    "plant": ObjectKind(None, upright=upright_stems),
    "flower": ObjectKind(None, upright=upright_stems),
}
TOP_KINDS = tuple(name for name, kind in KINDS.items() if kind.top is not None)
UPRIGHT_KINDS = tuple(name for name, kind in KINDS.items() if kind.upright is not None)
SIDE_KINDS = tuple(name for name, kind in KINDS.items() if kind.side)
LONG_KINDS = tuple(name for name, kind in KINDS.items() if kind.long)


def draw_top(
    kind: str, rng: np.random.Generator, light: Light, cx: float, cy: float, length: float, width: float, angle: float, **style: Any
) -> tuple[Sprite, float, dict[str, Any]]:
    """Draw ``kind`` seen from above in a (length x width) footprint centred at (cx, cy), rotated by
    ``angle`` degrees (length along the angle). Returns (sprite, height px, params).

    ``style["rise"]`` (px, optional): the object's top appears that far above its base, so a
    standing cup / mug / glass / can shows its side below (cx, cy) down to (cx, cy + rise)."""
    spec = KINDS.get(kind)
    if spec is None or spec.top is None:
        raise ValueError(f"unknown pick object kind {kind!r} (known: {', '.join(sorted(TOP_KINDS))})")
    rise = float(style.pop("rise", 0.0))
    extent = max(length, width) * 0.62 + 2
    # the patch also covers the side of a standing object, below its top
    patch = Patch(cx, cy + rise / 2, extent, extent + rise / 2, light, rng)
    patch.rise = rise if spec.side else 0.0
    params = spec.top(patch, cx, cy, length, width, angle, rng, **style)
    if patch.rise:
        params["rise"] = round(rise, 2)
    height = spec.height * min(length, width)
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


def draw_upright(
    kind: str, rng: np.random.Generator, light: Light, base_x: float, base_y: float, height: float, width: float, lean_deg: float
) -> tuple[Sprite, dict[str, Any]]:
    """Draw ``kind`` standing on the point (base_x, base_y), ``height`` px tall and ``width`` px wide,
    leaning by ``lean_deg`` (clockwise). The caller hides the part below the support (occlusion)."""
    spec = KINDS.get(kind)
    if spec is None or spec.upright is None:
        raise ValueError(f"unknown upright pick object kind {kind!r} (known: {', '.join(UPRIGHT_KINDS)})")
    extent = max(height, width) + 4
    patch = Patch(base_x, base_y, extent, extent, light, rng)
    up = axis_frame(base_x, base_y, -90.0 + lean_deg)  # u goes up along the object, v across
    params: dict[str, Any] = {
        "kind": kind,
        "base": [round(base_x, 2), round(base_y, 2)],
        "height": round(height, 2),
        "width": round(width, 2),
        "lean": round(lean_deg, 2),
    }
    params.update(spec.upright(patch, rng, base_x, base_y, height, width, lean_deg, up, kind))
    return patch.sprite(), params
