"""The style of a composited pair: clutter, the video-style START, the scene's light, the camera."""
from __future__ import annotations

from typing import Any

from datagen.canvas.camera import DEFOCUS_MIN_SIGMA_PX, apply_motion_blur, draw_motion_blur, light_pair, scene_light
from datagen.canvas.composite import PlacedPair
from datagen.canvas.jitter import photometric_jitter
from datagen.canvas.paste import free_table, paste_clutter
from datagen.canvas.settings import CameraSettings, CanvasSettings
from datagen.canvas.video import place_pick_object_in_start, sample_style
from slotnet.seeding import derive_seed


def _camera(pair: PlacedPair, settings: CameraSettings) -> dict[str, Any]:
    """Motion blur and the photometric jitter, drawn independently for START and END (in ``pair``;
    with the jitter on, the camera's JPEG of each frame goes to ``pair.start_jpeg`` / ``end_jpeg``).
    The scene light is on both frames already."""
    camera: dict[str, Any] = {}
    for name in ("start", "end"):
        frame = pair.start if name == "start" else pair.end
        frame_seed = derive_seed(pair.seed, "camera", name)
        streak = draw_motion_blur(frame_seed, settings, frame.shape[0])
        blur = None
        if streak is not None:
            frame, blur = apply_motion_blur(frame, *streak)
        record: dict[str, Any] = {"motion_blur": blur}
        jpeg = None
        if settings.photometric_jitter:
            frame, record["photometric_jitter"], jpeg = photometric_jitter(frame, frame_seed, settings)
        camera[name] = record
        if name == "start":
            pair.start, pair.start_jpeg = frame, jpeg
        else:
            pair.end, pair.end_jpeg = frame, jpeg
    return camera


def apply_style(pair: PlacedPair, settings: CanvasSettings) -> dict[str, Any]:
    """Turn the composited pair into its style and add what a camera adds, in ``pair`` (its frames
    may be changed in place or replaced); returns the sample-json extras. Every draw comes from
    ``pair.seed``. The masks of the triplet are not affected by anything done here."""
    style_settings = settings.style
    extras: dict[str, Any] = {}
    clutter = style_settings.clutter_copies[1] > 0 or style_settings.clutter_placements[1] > 0
    free = free_table(pair.transform, pair.alpha_roi) if style_settings.video_fraction > 0 or clutter else None
    if free is not None and clutter:
        extras["clutter"] = paste_clutter(pair, free, style_settings)
    style = sample_style(pair.seed, style_settings.video_fraction)
    if style == "video":
        assert free is not None
        info = place_pick_object_in_start(pair, free, style_settings)
        extras["pick_object_in_start"] = info
        if not info["placed"]:
            style = "removal"  # nowhere to put it: honestly a removal-style triplet
    extras["style"] = style
    gain, glare, sigma, light_info = scene_light(pair.size, pair.seed, settings.light)
    if light_info:
        extras["scene_light"] = light_info
    if sigma > DEFOCUS_MIN_SIGMA_PX or gain is not None or glare is not None:
        # the light is the same on both frames: END whole, START only where it differs (a blur
        # mixes pixels: that region grown by its reach); what the camera would have done per frame
        pair.start, pair.end = light_pair(pair.start, pair.end, gain, glare, sigma, pair.differing_box())
    extras["camera"] = _camera(pair, settings.camera)
    return extras
