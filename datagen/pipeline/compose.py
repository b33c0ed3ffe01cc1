"""The composition of triplets: per slot, removal and the work shared by its augmentations; per
augmentation, the placement on the canvas, the background, and the composited, encoded sample.

Every function takes what it uses: the backend object, its name (for messages), the config section,
the base seed. Seeds come from :func:`slotnet.seeding.derive_seed` of what the unit is.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from datagen import canvas
from datagen.pipeline.stages import PromptBook
from datagen.stage_types import (
    BackgroundPainter,
    BatchOutpainter,
    BatchRemoval,
    ObjectCentricImage,
    Outpainter,
    PromptResult,
    Removal,
    RemovalResult,
    SlotAnnotation,
)
from slotnet.errors import SampleError
from slotnet.imageio import differing_pixels, dilate_mask
from slotnet.seeding import derive_seed
from slotnet.triplets import encode_triplet, slugify

CHANGE_DILATE_PX = 2  # start/end crop differences are grown by this before warping (bilinear support)


def sample_key(task: str, source_id: str, slot_id: int, aug: int) -> str:
    """``egg_in_egg_carton_0003_s02_a017``: task slug (unless the source id starts with it), source id,
    slot, augmentation. Only letters, digits, '_' and '-' (webdataset splits keys at dots)."""
    safe = re.sub(r"[^A-Za-z0-9_\-]", "_", source_id)
    slug = slugify(task)
    stem = safe if safe.startswith(slug + "_") else f"{slug}_{safe}"
    return f"{stem}_s{slot_id:02d}_a{aug:03d}"


def check_source(image: ObjectCentricImage) -> None:
    """``SampleError`` unless the end image is uint8 (H, W, 3) and alpha and masks are (H, W)."""
    h, w = image.size
    end = image.end_image
    if end.dtype != np.uint8 or end.ndim != 3 or end.shape[2] != 3:
        raise SampleError(f"source {image.source_id}: end_image must be uint8 (H, W, 3), got {end.dtype} {end.shape}")
    if image.foreground_alpha.shape != (h, w):
        raise SampleError(f"source {image.source_id}: foreground_alpha {image.foreground_alpha.shape} != image {(h, w)}")
    for slot in image.slots:
        if slot.slot_mask.shape != (h, w) or slot.object_mask.shape != (h, w):
            raise SampleError(f"source {image.source_id} slot {slot.slot_id}: mask shapes differ from the image {(h, w)}")


# ------------------------------------------------------------------------------------------ per slot

@dataclass
class SlotWork:
    """Per-slot results shared by all augmentations of the slot (computed once)."""

    slot: SlotAnnotation
    start_crop: np.ndarray  # (h, w, 3) uint8
    start_alpha: np.ndarray  # (h, w) float32: foreground alpha of the START crop
    change: np.ndarray  # (h, w) bool: where start and end crops (or alphas) differ, dilated
    removal_info: dict[str, Any]
    mask_stack: np.ndarray  # (h, w, 3) uint8: slot, object, change (warped together, once per augmentation)
    # (h, w) float32: what an outpainter must keep, min(END alpha, START alpha); None when they agree.
    # An object sticking out past the placement object is foreground in END only: the background
    # under it must be painted too, or START (composited on that image) would still show it.
    keep_alpha: np.ndarray | None = None


def remove_slots(removal: Removal, image: ObjectCentricImage, slots: Sequence[SlotAnnotation], prompt: dict[str, str],
                 base_seed: int, batch_size: int) -> list[RemovalResult | SampleError]:
    """The removal result of each slot, or the SampleError that one slot raised.

    A :class:`BatchRemoval` backend gets the slots in groups of ``batch_size`` (one pipeline call
    each); a failing group is retried slot by slot so one bad slot does not cost the others.
    """
    units = [(image, slot, prompt, derive_seed(base_seed, "removal", image.task, image.source_id, slot.slot_id)) for slot in slots]
    group = max(1, int(batch_size))
    results: list[RemovalResult | SampleError] = []
    for first in range(0, len(units), group):
        chunk = units[first:first + group]
        if isinstance(removal, BatchRemoval) and len(chunk) > 1:
            try:
                results.extend(removal.remove_batch(chunk))
                continue
            except SampleError:
                pass  # fall through: find the slot that fails
        for unit in chunk:
            try:
                results.append(removal.remove(*unit))
            except SampleError as err:
                results.append(err)
    return results


def prepare_slot(image: ObjectCentricImage, slot: SlotAnnotation, result: RemovalResult, removal_name: str) -> SlotWork:
    """Per-slot work shared by all augmentations, from the removal ``result`` of ``slot``."""
    start = result.start_image
    if start.shape != image.end_image.shape or start.dtype != np.uint8:
        raise SampleError(f"removal {removal_name}: start crop {start.shape} {start.dtype} != end crop {image.end_image.shape}")
    # A source may know that the START foreground differs (an object sticking out of the placement)
    alpha = image.foreground_alpha.astype(np.float32, copy=False)
    start_alpha = alpha if slot.start_alpha is None else np.asarray(slot.start_alpha, dtype=np.float32)
    differs = differing_pixels(start, image.end_image) | (start_alpha != alpha)
    change = dilate_mask(differs, CHANGE_DILATE_PX)
    mask_stack = canvas.stack_masks([slot.slot_mask, slot.object_mask, change])
    keep_alpha = None if start_alpha is alpha else np.minimum(alpha, start_alpha)
    return SlotWork(slot, start, start_alpha, change, dict(result.info), mask_stack, keep_alpha)


# -------------------------------------------------------------------------------- per augmentation

@dataclass
class Placement:
    """One augmentation of one slot placed on the canvas."""

    aug: int
    seed: int
    variant: int
    prompt_result: PromptResult
    crop: canvas.PlacedCrop  # the transform and the ROI warps of the END crop and the masks


def place(image: ObjectCentricImage, work: SlotWork, aug: int, prompts: PromptBook, placement: canvas.PlacementSettings,
          base_seed: int) -> Placement:
    """Sample the unit's transform and warp the end crop, alpha and masks into its ROI."""
    seed = derive_seed(base_seed, image.task, image.source_id, work.slot.slot_id, aug)
    rng = np.random.default_rng(seed)
    variant = prompts.variant_of(aug)
    prompt_result = prompts.get(image.task, image.source_id, variant)
    box = canvas.object_box(image.foreground_alpha) if placement.fill is not None else None
    transform = canvas.sample_transform(image.size, placement, rng, object_box=box)
    crop = canvas.warp_crop(image, work.mask_stack, work.keep_alpha, transform,
                            f"source {image.source_id} slot {work.slot.slot_id} aug {aug}")
    return Placement(aug, seed, variant, prompt_result, crop)


class AlphaCanvas:
    """A reused (S, S) float32 canvas alpha: saves a 4 MB zero-fill per triplet at S = 1024."""

    def __init__(self) -> None:
        self._buffer: np.ndarray | None = None
        self._dirty: canvas.Roi | None = None

    def draw(self, size: int, alpha_roi: np.ndarray, roi: canvas.Roi) -> np.ndarray:
        """(S, S) float32 canvas alpha with ``alpha_roi`` at ``roi`` and zeros elsewhere. The buffer is
        reused by the next call: backends must not keep it past their call."""
        if self._buffer is None or self._buffer.shape != (size, size):
            self._buffer = np.zeros((size, size), dtype=np.float32)
        elif self._dirty is not None:
            x0, y0, x1, y1 = self._dirty
            self._buffer[y0:y1, x0:x1] = 0.0
        canvas.paste_roi(self._buffer, alpha_roi, roi)
        self._dirty = roi
        return self._buffer


def outpaint_backgrounds(outpainter: Outpainter, outpaint_name: str, placements: Sequence[Placement], size: int,
                         alpha_canvas: AlphaCanvas) -> list[tuple[np.ndarray, dict[str, Any]]]:
    """The background (S, S, 3) uint8 + info of each placement, through the outpaint backend.

    A :class:`BackgroundPainter` gives the background alone; the pipeline then composites end AND
    start on it (a start crop whose pick object stuck out past the placement object must not show
    it). Otherwise ``outpaint`` (or ``outpaint_batch`` of a :class:`BatchOutpainter`, for more than
    one placement) returns the full end image, which serves as the shared background.
    """
    results: list[tuple[np.ndarray, dict[str, Any]]] = []
    if isinstance(outpainter, BackgroundPainter):
        for p in placements:
            canvas_alpha = alpha_canvas.draw(size, p.crop.alpha_roi, p.crop.transform.roi)
            background, params = outpainter.background(size, canvas_alpha, p.prompt_result.prompt, derive_seed(p.seed, "outpaint"),
                                                        alpha_box=p.crop.transform.roi)
            results.append((background, {"backend": outpaint_name, "model": None, "params": params}))
    else:
        units = []
        for p in placements:
            roi = p.crop.transform.roi
            canvas_end = canvas.paste_roi(np.zeros((size, size, 3), dtype=np.uint8), p.crop.end_roi, roi)
            keep_alpha_roi = p.crop.keep_alpha_roi()
            keep_alpha = p.crop.alpha_roi if keep_alpha_roi is None else keep_alpha_roi
            canvas_alpha = canvas.paste_roi(np.zeros((size, size), dtype=np.float32), keep_alpha, roi)
            units.append((canvas_end, canvas_alpha, p.prompt_result.prompt, derive_seed(p.seed, "outpaint")))
        if isinstance(outpainter, BatchOutpainter) and len(units) > 1:
            results = list(outpainter.outpaint_batch(units))
        else:
            results = [outpainter.outpaint(*unit) for unit in units]
    for background, _ in results:
        if background.shape != (size, size, 3) or background.dtype != np.uint8:
            raise SampleError(f"outpaint {outpaint_name}: returned {background.shape} {background.dtype}, "
                              f"expected ({size}, {size}, 3) uint8")
    return results


def finish_triplet(image: ObjectCentricImage, work: SlotWork, p: Placement, background: np.ndarray, outpaint_info: dict[str, Any],
                   *, settings: canvas.CanvasSettings, base_seed: int, granularity: str, jpeg_quality: int,
                   backend_names: Mapping[str, str]) -> dict[str, Any]:
    """Composite start and end on the same background, style the pair and encode the webdataset sample.

    ``granularity`` is ``prompts.granularity``; ``backend_names`` maps each stage to its backend
    (recorded in the sample json).
    """
    start, end = canvas.composite_pair(background, p.crop, work.start_crop, work.start_alpha)
    pair = canvas.PlacedPair(start, end, image, work.slot, p.crop, p.seed, differs=canvas.start_change_box(p.crop))
    extras = canvas.apply_style(pair, settings)
    meta = {
        "task": image.task,
        "source_id": image.source_id,
        "slot_id": work.slot.slot_id,
        "aug_index": p.aug,
        "seed": p.seed,
        "base_seed": base_seed,
        "object_name": work.slot.object_name,
        "transform": pair.transform.to_dict(),
        "backends": dict(backend_names),
        "models": {"removal": work.removal_info.get("model"), "prompts": p.prompt_result.info.get("model"),
                   "outpaint": outpaint_info.get("model")},
        "removal": work.removal_info,
        "prompt_info": dict(p.prompt_result.info, variant=p.variant, granularity=granularity),
        "outpaint": outpaint_info,
        "prompt": p.prompt_result.prompt,
        "source_params": image.params,
        **extras,
    }
    key = sample_key(image.task, image.source_id, work.slot.slot_id, p.aug)
    return encode_triplet(key, pair.start, pair.end, pair.slot_mask(), pair.object_mask(), meta, jpeg_quality,
                          start_jpeg=pair.start_jpeg, end_jpeg=pair.end_jpeg)
