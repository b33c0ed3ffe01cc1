"""The procedural renderer: object-centric images of placement objects with slots, for every task.

    from datagen.render import render_task
    result = render_task(get_task("egg in egg carton"), size=384, seed=7)
    result.end_image, result.start_images[slot_id], result.slot_masks[slot_id], result.params

One module per family (``grid_tray``, ``compartment``, ``flat_seat``, ``narrow_slot``, ``holder``)
builds a :class:`~datagen.render.scene.Scene` from the task's ``params``; this module adds the
light, the camera perspective (datagen.render.randomize) and records every sampled parameter.
"""
from __future__ import annotations

import importlib
from dataclasses import replace
from typing import Any

import numpy as np

from datagen.render.draw import Light
from datagen.render.randomize import DR_STREAM, RenderRandomization, SceneRandomizer, camera_homography
from datagen.render.scene import RenderResult, finalize, tilt_homography

FAMILY_MODULES = {
    "grid_tray": "datagen.render.grid_tray",
    "compartment": "datagen.render.compartment",
    "flat_seat": "datagen.render.flat_seat",
    "narrow_slot": "datagen.render.narrow_slot",
    "holder": "datagen.render.holder",
}
FRONT_VIEW_FAMILIES = ("narrow_slot", "holder")  # drawn from the front and above, not from the top


def render(family: str, params: dict[str, Any], size: int, seed: int, task: str = "",
           randomize: RenderRandomization | None = None) -> RenderResult:
    """Render one object-centric image of ``family`` with ``params``; long side ``size`` px.

    ``randomize``: the domain-randomization settings (default: those of datagen/defaults.yaml)."""
    if family not in FAMILY_MODULES:
        raise ValueError(f"unknown renderer family {family!r} (known: {', '.join(FAMILY_MODULES)})")
    settings = randomize if randomize is not None else RenderRandomization.from_config(None)
    rng = np.random.default_rng(seed)
    dr_rng = np.random.default_rng([int(seed), DR_STREAM])
    front = family in FRONT_VIEW_FAMILIES
    if front:
        # front views: the light comes from above (towards the top of the image), left or right
        azimuth = float(rng.uniform(-150, -30))
    else:
        # light from the upper half of the image, as in most photos: shading reads as convex / concave
        azimuth = float(rng.uniform(-170, -10))
    elevation = float(rng.uniform(35, 70))
    light = Light.from_angles(azimuth, elevation, ambient=float(rng.uniform(0.38, 0.55)))
    lo, hi = settings.specular_gain
    light = replace(light, specular_gain=float(dr_rng.uniform(lo, hi)) if hi > lo else lo)
    module = importlib.import_module(FAMILY_MODULES[family])
    # the camera tilt off the drawn view. Top views: the camera looks down at tilt_deg from the
    # vertical with the far side towards the top of the image (give or take 25 deg), and standing
    # objects are drawn showing their sides (view_deg). Front views: tilted any way, by half as much.
    max_tilt = settings.perspective_deg * (0.5 if front else 1.0)
    tilt_deg = float(dr_rng.uniform(0.0, max_tilt)) if max_tilt > 0 else 0.0
    tilt_azimuth = float(dr_rng.uniform(0.0, 360.0)) if front else float(dr_rng.uniform(-25.0, 25.0))
    f_lo, f_hi = settings.focal
    focal = float(dr_rng.uniform(f_lo, f_hi)) if f_hi > f_lo else f_lo
    view_deg = 0.0 if front else tilt_deg
    scene = module.build(params, rng, light, int(size), view_deg=view_deg, dr=SceneRandomizer(settings, dr_rng))
    # front views keep a mild keystone (they are drawn from the front and a little above)
    keystone = float(rng.uniform(0.0, 0.12)) if front else 0.0
    squash = float(rng.uniform(0.0, 0.08)) if front else 0.0
    skew = float(rng.uniform(-0.03, 0.03))
    camera = camera_homography(scene.height, scene.width, tilt_deg, tilt_azimuth, focal)
    homography = camera @ tilt_homography(scene.height, scene.width, keystone, squash, skew)
    homography /= homography[2, 2]
    result = finalize(scene, homography)
    result.params.update({
        "renderer": "procedural",
        "family": family,
        "task": task,
        "seed": int(seed),
        "size": [scene.height, scene.width],
        "light": {"azimuth_deg": round(azimuth, 3), "elevation_deg": round(elevation, 3), "ambient": round(light.ambient, 4)},
        "tilt": {"keystone": round(keystone, 4), "squash": round(squash, 4), "skew": round(skew, 4), "view_deg": round(view_deg, 3)},
        "camera": {"tilt_deg": round(tilt_deg, 4), "azimuth_deg": round(tilt_azimuth, 4), "focal": round(focal, 4),
                   "specular_gain": round(light.specular_gain, 4),
                   "homography": [[round(float(v), 10) for v in row] for row in homography]},
        "randomization": scene.dr.record,
        "task_params": params,
    })
    return result


def render_task(spec: Any, size: int, seed: int, randomize: RenderRandomization | None = None) -> RenderResult:
    """Render a :class:`datagen.tasks.TaskSpec` (``family`` + ``params``)."""
    return render(spec.family, dict(spec.params), size, seed, task=spec.name, randomize=randomize)
