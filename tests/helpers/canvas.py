"""The canvas stage driven as the pipeline drives it, for the canvas tests."""
from __future__ import annotations

import numpy as np

from datagen import canvas
from datagen.stage_types import ObjectCentricImage, SlotAnnotation


def canvas_settings(canvas_keys: dict) -> canvas.CanvasSettings:
    """The canvas settings of datagen/defaults.yaml with ``canvas_keys`` over them."""
    return canvas.CanvasSettings.from_config({"canvas": canvas_keys})


def sample_transform(crop_size: tuple[int, int], canvas_keys: dict, rng: np.random.Generator,
                      object_box: canvas.Roi | None = None) -> canvas.CanvasTransform:
    return canvas.sample_transform(crop_size, canvas_settings(canvas_keys).placement, rng, object_box=object_box)


def apply_style(start: np.ndarray, end: np.ndarray, image: ObjectCentricImage, slot: SlotAnnotation,
                 t: canvas.CanvasTransform, alpha_roi: np.ndarray, seed: int, canvas_keys: dict) -> tuple:
    """``canvas.apply_style`` of the pair as the pipeline builds it: (start, end, extras)."""
    stack = canvas.stack_masks([slot.slot_mask, slot.object_mask, np.zeros_like(slot.slot_mask)])
    crop = canvas.warp_crop(image, stack, None, t, "test")
    np.testing.assert_array_equal(crop.alpha_roi, alpha_roi)
    pair = canvas.PlacedPair(start, end, image, slot, crop, seed)
    extras = canvas.apply_style(pair, canvas_settings(canvas_keys))
    return pair.start, pair.end, extras
