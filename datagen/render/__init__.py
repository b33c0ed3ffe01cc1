"""The procedural renderer: object-centric images of placement objects with slots, for every task.

    from datagen.render import render_task
    result = render_task(get_task("egg in egg carton"), size=384, seed=7)
    result.end_image, result.start_images[slot_id], result.slot_masks[slot_id], result.params

One module per family (``grid_tray``, ``compartment``, ``flat_seat``, ``narrow_slot``, ``holder``)
builds a :class:`~datagen.render.scene.Scene` from the task's ``params``; this module adds the
light, the mild perspective tilt, and records every sampled parameter.
"""
from __future__ import annotations

import importlib
from typing import Any

import numpy as np

from datagen.render.draw import Light
from datagen.render.scene import RenderResult, finalize, tilt_homography

FAMILY_MODULES = {
    "grid_tray": "datagen.render.grid_tray",
    "compartment": "datagen.render.compartment",
    "flat_seat": "datagen.render.flat_seat",
    "narrow_slot": "datagen.render.narrow_slot",
    "holder": "datagen.render.holder",
}
FRONT_VIEW_FAMILIES = ("narrow_slot", "holder")  # drawn from the front and above, not from the top


def render(family: str, params: dict[str, Any], size: int, seed: int, task: str = "") -> RenderResult:
    """Render one object-centric image of ``family`` with ``params``; long side ``size`` px."""
    if family not in FAMILY_MODULES:
        raise ValueError(f"unknown renderer family {family!r} (known: {', '.join(FAMILY_MODULES)})")
    rng = np.random.default_rng(seed)
    if family in FRONT_VIEW_FAMILIES:
        # front views: the light comes from above (towards the top of the image), left or right
        azimuth = float(rng.uniform(-150, -30))
    else:
        # light from the upper half of the image, as in most photos: shading reads as convex / concave
        azimuth = float(rng.uniform(-170, -10))
    elevation = float(rng.uniform(35, 70))
    light = Light.from_angles(azimuth, elevation, ambient=float(rng.uniform(0.38, 0.55)))
    module = importlib.import_module(FAMILY_MODULES[family])
    # top views: the camera looks down at view_deg from the vertical; the scene is drawn from straight
    # above (standing objects already showing their sides) and squashed by cos(view_deg)
    view_deg = 0.0 if family in FRONT_VIEW_FAMILIES else float(rng.uniform(8.0, 28.0))
    scene = module.build(params, rng, light, int(size), view_deg=view_deg)
    keystone = float(rng.uniform(0.0, 0.12))
    squash = float(rng.uniform(0.0, 0.08)) if family in FRONT_VIEW_FAMILIES else float(1.0 - np.cos(np.deg2rad(view_deg)))
    skew = float(rng.uniform(-0.03, 0.03))
    homography = tilt_homography(scene.height, scene.width, keystone, squash, skew)
    result = finalize(scene, homography)
    result.params.update({
        "renderer": "procedural",
        "family": family,
        "task": task,
        "seed": int(seed),
        "size": [scene.height, scene.width],
        "light": {"azimuth_deg": round(azimuth, 3), "elevation_deg": round(elevation, 3), "ambient": round(light.ambient, 4)},
        "tilt": {"keystone": round(keystone, 4), "squash": round(squash, 4), "skew": round(skew, 4), "view_deg": round(view_deg, 3)},
        "task_params": params,
    })
    return result


def render_task(spec: Any, size: int, seed: int) -> RenderResult:
    """Render a :class:`datagen.tasks.TaskSpec` (``family`` + ``params``)."""
    return render(spec.family, dict(spec.params), size, seed, task=spec.name)
