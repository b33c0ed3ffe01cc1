"""The build pipeline: source -> removal -> prompt -> canvas -> outpaint -> shard, one way.

Work is planned before anything runs, from the config alone:

* **units**: (task, source_id, slot_id, aug_index); each derives its seed with
  :func:`datagen.seeding.unit_seed`, so the output never depends on execution order;
* **splits**: by source id, per task (``splits.val`` / ``splits.test`` fractions of the sources,
  rounded), from a hash of (task, source_id) only, so a source is never in two splits;
* **shards**: each shard owns a fixed list of sources (greedy packing to about
  ``shards.max_samples`` triplets, estimated from one probe render per task); every triplet of a
  source goes into that source's shard. Shard j of a split goes to rank ``j % world_size`` with name
  ``{split}-{rank:03d}-{j // world_size:06d}.tar``. Fixed shard contents make resume exact and
  ranks disjoint.

Each source is loaded (rendered) once; each slot's removal runs once; each augmentation warps only
its ROI. ``workers`` > 1 runs sources in a spawn pool; the main process writes the shards in plan
order, so the bytes do not depend on ``workers``.
"""
from __future__ import annotations

import functools
import math
import multiprocessing
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import cv2
import numpy as np

from datagen import canvas as cv
from datagen import manifest as mf
from datagen.outpaint import OUTPAINT
from datagen.prompts import PROMPTS
from datagen.removal import REMOVAL
from datagen.seeding import unit_fraction, unit_seed
from datagen.shards import TMP_SUFFIX, ShardWriter, shard_name
from datagen.sources import SOURCES
from datagen.types import PROMPT_KEYS, ObjectCentricImage, PromptResult, RemovalResult, SlotAnnotation
from slotnet.config import Config, to_config
from slotnet.errors import SampleError, UserError
from slotnet.imageio import dilate_mask
from slotnet.triplets import SPLITS, encode_triplet, slugify

STAGES = ("source", "removal", "prompts", "outpaint")
REGISTRIES = {"source": SOURCES, "removal": REMOVAL, "prompts": PROMPTS, "outpaint": OUTPAINT}
CHANGE_DILATE_PX = 2  # start/end crop differences are grown by this before warping (bilinear support)

Log = Callable[[str], None]


def stderr_log(message: str) -> None:
    print(f"datagen: {message}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------- config

def validate_config(cfg: Config) -> None:
    """Range checks the type checks of load_config cannot do (one-line UserErrors naming the key)."""
    def need(ok: bool, key: str, what: str) -> None:
        if not ok:
            raise UserError(f"config: {key} must be {what}, got {_get(cfg, key)!r}")

    need(cfg.num_sources >= 1, "num_sources", ">= 1")
    need(cfg.per_slot >= 1, "per_slot", ">= 1")
    need(cfg.workers >= 1, "workers", ">= 1")
    need(cfg.canvas.size >= 16, "canvas.size", ">= 16")
    need(isinstance(cfg.canvas.scale, list) and len(cfg.canvas.scale) == 2 and 0 < cfg.canvas.scale[0] <= cfg.canvas.scale[1] <= 1,
         "canvas.scale", "[lo, hi] with 0 < lo <= hi <= 1")
    need(cfg.canvas.rotation_deg >= 0, "canvas.rotation_deg", ">= 0")
    need(0 <= cfg.canvas.margin < 0.5, "canvas.margin", "in [0, 0.5)")
    need(0 <= cfg.splits.val < 1, "splits.val", "in [0, 1)")
    need(0 <= cfg.splits.test < 1, "splits.test", "in [0, 1)")
    need(cfg.splits.val + cfg.splits.test < 1, "splits.test", "such that splits.val + splits.test < 1")
    need(cfg.shards.max_samples >= 1, "shards.max_samples", ">= 1")
    need(1 <= cfg.shards.jpeg_quality <= 100, "shards.jpeg_quality", "in [1, 100]")
    need(cfg.prompts.granularity in ("task", "source"), "prompts.granularity", "task or source")
    need(cfg.prompts.variants >= 1, "prompts.variants", ">= 1")
    cv.validate_config(cfg)  # the domain-randomization keys (canvas.*, source.*, outpaint.*)


def _get(cfg: Mapping[str, Any], key: str) -> Any:
    node: Any = cfg
    for part in key.split("."):
        node = node[part]
    return node


# ----------------------------------------------------------------------------------------- backends

@dataclass(frozen=True)
class BackendChoice:
    name: str
    reason: str


def source_context(cfg: Config, source_name: str) -> dict[str, Any]:
    """What later stages may know about the source: does it render true start images (oracle)?"""
    cls = SOURCES.backend_class(source_name)
    oracle = getattr(cls, "oracle", None)
    if oracle is None:
        oracle = getattr(cls, "oracle_starts", source_name == "procedural")
    return {"oracle": bool(oracle), "source": source_name}


def resolve_backends(cfg: Config) -> dict[str, BackendChoice]:
    """``*.backend`` (auto or a name) -> the backend each stage uses, with the one-line reason."""
    name, reason = SOURCES.resolve(cfg.source.backend, cfg, {})
    choices = {"source": BackendChoice(name, reason)}
    context = source_context(cfg, name)
    for stage in ("removal", "prompts", "outpaint"):
        chosen, why = REGISTRIES[stage].resolve(cfg[stage].backend, cfg, context)
        choices[stage] = BackendChoice(chosen, why)
    return choices


class Stages:
    """The four stage backends of one process, each created (models loaded) on first use: the main
    process of a ``workers`` > 1 build only plans, so it never loads removal/prompt/outpaint models."""

    def __init__(self, cfg: Config, choices: Mapping[str, BackendChoice]) -> None:
        self.cfg = cfg
        self.names = {k: v.name for k, v in choices.items()}
        self._prompt_cache: dict[tuple, PromptResult] = {}
        # the last shard-packing probe render, reused when that source is built (bounded: one image)
        self._preloaded: tuple[tuple[str, str, int], ObjectCentricImage] | None = None
        self._alpha_canvas: np.ndarray | None = None  # reused (S, S) float32 buffer: saves a 4 MB zero-fill per triplet
        self._alpha_dirty: cv.Roi | None = None

    @functools.cached_property
    def source(self) -> Any:
        return SOURCES.create(self.names["source"], self.cfg)

    @functools.cached_property
    def removal(self) -> Any:
        return REMOVAL.create(self.names["removal"], self.cfg)

    @functools.cached_property
    def prompts(self) -> Any:
        return PROMPTS.create(self.names["prompts"], self.cfg)

    @functools.cached_property
    def outpaint(self) -> Any:
        return OUTPAINT.create(self.names["outpaint"], self.cfg)

    def canvas_alpha(self, size: int, alpha_roi: np.ndarray, roi: cv.Roi) -> np.ndarray:
        """(S, S) float32 canvas alpha with ``alpha_roi`` at ``roi`` and zeros elsewhere. The buffer is
        reused by the next triplet: backends must not keep it past their call."""
        if self._alpha_canvas is None or self._alpha_canvas.shape != (size, size):
            self._alpha_canvas = np.zeros((size, size), dtype=np.float32)
        elif self._alpha_dirty is not None:
            x0, y0, x1, y1 = self._alpha_dirty
            self._alpha_canvas[y0:y1, x0:x1] = 0.0
        cv.paste_roi(self._alpha_canvas, alpha_roi, roi)
        self._alpha_dirty = roi
        return self._alpha_canvas

    def load_source(self, task: str, source_id: str, seed: int, keep: bool = False) -> ObjectCentricImage:
        """``source.load`` (deterministic), served from the probe cache when it holds this source."""
        key = (task, source_id, seed)
        if self._preloaded is not None and self._preloaded[0] == key:
            image = self._preloaded[1]
            self._preloaded = None
            return image
        image = self.source.load(task, source_id, seed)
        if keep:
            self._preloaded = (key, image)
        return image

    def prompt(self, task: str, source_id: str, variant: int) -> PromptResult:
        """Cached by (task, backend, model, granularity unit, variant): one generation per key."""
        cfg = self.cfg.prompts
        unit = task if cfg.granularity == "task" else source_id
        key = (task, self.names["prompts"], cfg.model, cfg.granularity, unit, variant)
        if key not in self._prompt_cache:
            seed = unit_seed(self.cfg.seed, "prompt", task, cfg.granularity, unit, variant)
            result = self.prompts.generate(task, seed)
            if tuple(sorted(result.prompt)) != tuple(sorted(PROMPT_KEYS)):
                raise SampleError(f"prompts backend {self.names['prompts']}: prompt keys {sorted(result.prompt)} != {list(PROMPT_KEYS)}")
            self._prompt_cache[key] = result
        return self._prompt_cache[key]


# ------------------------------------------------------------------------------------------ planning

@dataclass(frozen=True)
class SourceRef:
    task: str
    source_id: str
    split: str


@dataclass
class ShardPlan:
    name: str
    split: str
    rank: int
    index: int
    sources: list[SourceRef]


@dataclass
class BuildPlan:
    tasks: list[str]
    world_size: int
    shards: list[ShardPlan]
    slots_estimate: dict[str, int]
    split_sources: dict[str, int]

    def summary(self) -> dict[str, Any]:
        return {
            "shards": len(self.shards),
            "sources_per_split": dict(self.split_sources),
            "slots_estimate": dict(self.slots_estimate),
        }


def assign_splits(task: str, source_ids: Sequence[str], val: float, test: float) -> dict[str, str]:
    """source_id -> split. Sources ordered by a hash of (task, source_id) (seed-independent, so a
    photo keeps its split across seeds); the first round(n*test) go to test, the next round(n*val) to val."""
    ordered = sorted(source_ids, key=lambda sid: (unit_fraction(0, "split", task, sid), sid))
    n = len(ordered)
    n_test = int(math.floor(n * test + 0.5))
    n_val = int(math.floor(n * val + 0.5))
    if n_test + n_val >= n and n > 0:  # never leave train empty because of rounding
        n_val = max(0, n - 1 - n_test)
    out = {}
    for i, sid in enumerate(ordered):
        out[sid] = "test" if i < n_test else ("val" if i < n_test + n_val else "train")
    return out


def source_seed(cfg: Config, task: str, source_id: str) -> int:
    return unit_seed(cfg.seed, "source", task, source_id)


def probe_slots(stages: Stages, cfg: Config, task: str, source_ids: Sequence[str]) -> int:
    """Filled slots of the first loadable source (1 if none loads): the shard-packing estimate."""
    for sid in list(source_ids)[:3]:
        try:
            return max(1, len(stages.load_source(task, sid, source_seed(cfg, task, sid), keep=True).slots))
        except SampleError:
            continue
    return 1


def make_plan(cfg: Config, stages: Stages, tasks: Sequence[str], world_size: int) -> BuildPlan:
    by_split: dict[str, list[tuple[SourceRef, int]]] = {s: [] for s in SPLITS}
    estimates: dict[str, int] = {}
    for task in tasks:
        ids = sorted(stages.source.source_ids(task))
        stems: dict[str, str] = {}
        for sid in ids:
            if "." in sid or not sid:
                raise UserError(f"source {stages.names['source']}: source id {sid!r} of task {task!r} must be non-empty without dots")
            stem = sample_key(task, sid, 0, 0)
            if stem in stems:
                raise UserError(f"source {stages.names['source']}: source ids {stems[stem]!r} and {sid!r} of task {task!r} give the same sample keys")
            stems[stem] = sid
        estimates[task] = probe_slots(stages, cfg, task, ids) if ids else 0
        splits = assign_splits(task, ids, cfg.splits.val, cfg.splits.test)
        for sid in ids:
            by_split[splits[sid]].append((SourceRef(task, sid, splits[sid]), estimates[task] * cfg.per_slot))
    shards: list[ShardPlan] = []
    for split in SPLITS:
        groups: list[list[SourceRef]] = []
        filled = 0
        for ref, expected in by_split[split]:
            if not groups or (filled + expected > cfg.shards.max_samples and groups[-1]):
                groups.append([])
                filled = 0
            groups[-1].append(ref)
            filled += expected
        for j, group in enumerate(groups):
            rank, index = j % world_size, j // world_size
            shards.append(ShardPlan(shard_name(split, rank, index), split, rank, index, group))
    return BuildPlan(list(tasks), world_size, shards, estimates, {s: len(v) for s, v in by_split.items()})


# ------------------------------------------------------------------------------------- the triplets

def sample_key(task: str, source_id: str, slot_id: int, aug: int) -> str:
    """``egg_in_egg_carton_0003_s02_a017``: task slug (unless the source id starts with it), source id,
    slot, augmentation. Only letters, digits, '_' and '-' (webdataset splits keys at dots)."""
    safe = re.sub(r"[^A-Za-z0-9_\-]", "_", source_id)
    slug = slugify(task)
    stem = safe if safe.startswith(slug + "_") else f"{slug}_{safe}"
    return f"{stem}_s{slot_id:02d}_a{aug:03d}"


def _check_source(image: ObjectCentricImage) -> None:
    h, w = image.size
    if image.end_image.dtype != np.uint8 or image.end_image.ndim != 3 or image.end_image.shape[2] != 3:
        raise SampleError(f"source {image.source_id}: end_image must be uint8 (H, W, 3), got {image.end_image.dtype} {image.end_image.shape}")
    if image.foreground_alpha.shape != (h, w):
        raise SampleError(f"source {image.source_id}: foreground_alpha {image.foreground_alpha.shape} != image {(h, w)}")
    for slot in image.slots:
        if slot.slot_mask.shape != (h, w) or slot.object_mask.shape != (h, w):
            raise SampleError(f"source {image.source_id} slot {slot.slot_id}: mask shapes differ from the image {(h, w)}")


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


def remove_slots(stages: Stages, image: ObjectCentricImage, slots: Sequence[SlotAnnotation]) -> list[RemovalResult | SampleError]:
    """The removal result of each slot, or the SampleError that one slot raised.

    A backend with ``remove_batch`` gets the slots in groups of ``removal.batch_size`` (one pipeline
    call each); a failing group is retried slot by slot so one bad slot does not cost the others.
    """
    cfg = stages.cfg
    prompt = stages.prompt(image.task, image.source_id, 0).prompt
    units = [(image, slot, prompt, unit_seed(cfg.seed, "removal", image.task, image.source_id, slot.slot_id)) for slot in slots]
    batched = getattr(stages.removal, "remove_batch", None)
    group = max(1, int(cfg.removal.batch_size))
    results: list[RemovalResult | SampleError] = []
    for first in range(0, len(units), group):
        chunk = units[first:first + group]
        if callable(batched) and len(chunk) > 1:
            try:
                results.extend(batched(chunk))
                continue
            except SampleError:
                pass  # fall through: find the slot that fails
        for unit in chunk:
            try:
                results.append(stages.removal.remove(*unit))
            except SampleError as err:
                results.append(err)
    return results


def prepare_slot(stages: Stages, image: ObjectCentricImage, slot: SlotAnnotation, result: RemovalResult) -> SlotWork:
    """Per-slot work shared by all augmentations, from the removal ``result`` of ``slot``."""
    start = result.start_image
    if start.shape != image.end_image.shape or start.dtype != np.uint8:
        raise SampleError(f"removal {stages.names['removal']}: start crop {start.shape} {start.dtype} != end crop {image.end_image.shape}")
    # A source may know that the START foreground differs (an object sticking out of the placement)
    start_alpha = getattr(slot, "start_alpha", None)
    alpha = image.foreground_alpha.astype(np.float32, copy=False)
    start_alpha = alpha if start_alpha is None else np.asarray(start_alpha, dtype=np.float32)
    differs = np.any(start != image.end_image, axis=2) | (start_alpha != alpha)
    change = dilate_mask(differs, CHANGE_DILATE_PX)
    mask_stack = cv.stack_masks([slot.slot_mask, slot.object_mask, change])
    keep_alpha = None if start_alpha is alpha else np.minimum(alpha, start_alpha)
    return SlotWork(slot, start, start_alpha, change, dict(result.info), mask_stack, keep_alpha)


@dataclass
class Placement:
    """One augmentation of one slot placed on the canvas (ROI arrays; the canvas is ``roi`` of S x S)."""

    aug: int
    seed: int
    variant: int
    prompt_result: PromptResult
    transform: cv.CanvasTransform
    end_roi: np.ndarray  # (rh, rw, 3) uint8
    alpha_roi: np.ndarray  # (rh, rw) float32
    slot_roi: np.ndarray  # (rh, rw) bool
    object_roi: np.ndarray  # (rh, rw) bool
    change_roi: np.ndarray  # (rh, rw) bool
    keep_alpha_roi: np.ndarray | None = None  # (rh, rw) float32, see SlotWork.keep_alpha


def place(stages: Stages, image: ObjectCentricImage, work: SlotWork, aug: int) -> Placement:
    """Sample the unit's transform and warp the end crop, alpha and masks into its ROI."""
    cfg = stages.cfg
    seed = unit_seed(cfg.seed, image.task, image.source_id, work.slot.slot_id, aug)
    rng = np.random.default_rng(seed)
    variant = aug % cfg.prompts.variants
    prompt_result = stages.prompt(image.task, image.source_id, variant)
    transform = cv.sample_transform(image.size, cfg.canvas, rng)
    matrix, roi = transform.matrix, transform.roi
    end_roi = cv.warp_image(image.end_image, matrix, roi)
    alpha_roi = cv.warp_alpha(image.foreground_alpha, matrix, roi)
    slot_roi, object_roi, change_roi = cv.warp_mask_stack(work.mask_stack, 3, matrix, roi)
    if not slot_roi.any():
        raise SampleError(f"source {image.source_id} slot {work.slot.slot_id} aug {aug}: slot mask is empty after the canvas transform")
    keep_alpha_roi = None if work.keep_alpha is None else cv.warp_alpha(work.keep_alpha, matrix, roi)
    return Placement(aug, seed, variant, prompt_result, transform, end_roi, alpha_roi, slot_roi, object_roi,
                     change_roi, keep_alpha_roi)


def outpaint_backgrounds(stages: Stages, placements: Sequence[Placement]) -> list[tuple[np.ndarray, dict[str, Any]]]:
    """The background (S, S, 3) uint8 + info of each placement, through the outpaint backend.

    A backend with ``background(size, canvas_alpha, prompt, seed)`` gives the background alone; the
    pipeline then composites end AND start on it (a start crop whose pick object stuck out past the
    placement object must not show it). Otherwise ``outpaint`` (or ``outpaint_batch`` when
    ``outpaint.batch_size`` > 1) returns the full end image, which serves as the shared background.
    """
    cfg = stages.cfg
    size = cfg.canvas.size
    background_only = getattr(stages.outpaint, "background", None)
    batched = getattr(stages.outpaint, "outpaint_batch", None)
    results: list[tuple[np.ndarray, dict[str, Any]]] = []
    if callable(background_only):
        for p in placements:
            canvas_alpha = stages.canvas_alpha(size, p.alpha_roi, p.transform.roi)
            background, params = background_only(size, canvas_alpha, p.prompt_result.prompt, unit_seed(p.seed, "outpaint"))
            results.append((background, {"backend": stages.names["outpaint"], "model": None, "params": params}))
    else:
        units = []
        for p in placements:
            roi = p.transform.roi
            canvas_end = cv.paste_roi(np.zeros((size, size, 3), dtype=np.uint8), p.end_roi, roi)
            keep_alpha = p.alpha_roi if p.keep_alpha_roi is None else p.keep_alpha_roi
            canvas_alpha = cv.paste_roi(np.zeros((size, size), dtype=np.float32), keep_alpha, roi)
            units.append((canvas_end, canvas_alpha, p.prompt_result.prompt, unit_seed(p.seed, "outpaint")))
        if callable(batched) and len(units) > 1:
            results = list(batched(units))
        else:
            results = [stages.outpaint.outpaint(*unit) for unit in units]
    for background, _ in results:
        if background.shape != (size, size, 3) or background.dtype != np.uint8:
            raise SampleError(f"outpaint {stages.names['outpaint']}: returned {background.shape} {background.dtype}, expected ({size}, {size}, 3) uint8")
    return results


def finish_triplet(stages: Stages, image: ObjectCentricImage, work: SlotWork, p: Placement,
                   background: np.ndarray, outpaint_info: dict[str, Any]) -> dict[str, Any]:
    """Composite start and end on the same background and encode the webdataset sample."""
    cfg = stages.cfg
    size = cfg.canvas.size
    transform = p.transform
    matrix, roi = transform.matrix, transform.roi
    x0, y0, x1, y1 = roi
    # The pipeline composites BOTH crops on the same background: start == end wherever the crops agree.
    changed = cv.sub_roi(roi, p.change_roi)
    if changed is not None:
        sx0, sy0, sx1, sy1 = changed
        start_background = background[sy0:sy1, sx0:sx1].copy()  # before `end` is drawn into the buffer
    # the background array is ours (a fresh array per call): draw END into it instead of copying 3 MB
    end = background if background.flags.writeable and background.flags.c_contiguous else background.copy()
    end[y0:y1, x0:x1] = cv.blend(p.end_roi, end[y0:y1, x0:x1], p.alpha_roi)
    start = end.copy()
    if changed is not None:
        start_patch = cv.warp_image(work.start_crop, matrix, changed)
        start_alpha_patch = cv.warp_alpha(work.start_alpha, matrix, changed)
        blended = cv.blend(start_patch, start_background, start_alpha_patch)
        inside = p.change_roi[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0]
        region = start[sy0:sy1, sx0:sx1]
        region[inside] = blended[inside]

    start, end, extras = cv.apply_style(start, end, image, work.slot, transform, p.alpha_roi, p.seed, cfg.canvas)

    slot_mask = cv.full_mask(p.slot_roi, roi, size)
    object_mask = cv.full_mask(p.object_roi, roi, size)
    meta = {
        "task": image.task,
        "source_id": image.source_id,
        "slot_id": work.slot.slot_id,
        "aug_index": p.aug,
        "seed": p.seed,
        "base_seed": cfg.seed,
        "object_name": work.slot.object_name,
        "transform": transform.to_dict(),
        "backends": dict(stages.names),
        "models": {"removal": work.removal_info.get("model"), "prompts": p.prompt_result.info.get("model"),
                   "outpaint": outpaint_info.get("model")},
        "removal": work.removal_info,
        "prompt_info": dict(p.prompt_result.info, variant=p.variant, granularity=cfg.prompts.granularity),
        "outpaint": outpaint_info,
        "prompt": p.prompt_result.prompt,
        "source_params": image.params,
        **extras,
    }
    key = sample_key(image.task, image.source_id, work.slot.slot_id, p.aug)
    return encode_triplet(key, start, end, slot_mask, object_mask, meta, cfg.shards.jpeg_quality)


def make_triplet(stages: Stages, image: ObjectCentricImage, work: SlotWork, aug: int) -> dict[str, Any]:
    """One augmentation of one slot -> the encoded webdataset sample (place, outpaint, composite)."""
    placement = place(stages, image, work, aug)
    ((background, info),) = outpaint_backgrounds(stages, [placement])
    return finish_triplet(stages, image, work, placement, background, info)


@dataclass
class SourceResult:
    ref: SourceRef
    samples: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[dict[str, Any]] = field(default_factory=list)


def _skip(ref: SourceRef, stage: str, reason: str, slot_id: int | None = None, aug: int | None = None, triplets: int = 1) -> dict[str, Any]:
    return {"task": ref.task, "source_id": ref.source_id, "split": ref.split, "slot_id": slot_id,
            "aug_index": aug, "stage": stage, "reason": str(reason), "triplets": triplets}


def process_source(stages: Stages, ref: SourceRef) -> SourceResult:
    """All triplets of one source (rendered/loaded ONCE). Bad items become skip records."""
    cfg = stages.cfg
    out = SourceResult(ref)
    try:
        image = stages.load_source(ref.task, ref.source_id, source_seed(cfg, ref.task, ref.source_id))
        _check_source(image)
    except SampleError as err:
        out.skipped.append(_skip(ref, "source", err, triplets=0))
        return out
    if not image.slots:
        out.skipped.append(_skip(ref, "source", "no filled slots", triplets=0))
        return out
    slots = sorted(image.slots, key=lambda s: s.slot_id)
    for slot, removed in zip(slots, remove_slots(stages, image, slots)):
        try:
            if isinstance(removed, SampleError):
                raise removed
            work = prepare_slot(stages, image, slot, removed)
        except SampleError as err:
            out.skipped.append(_skip(ref, "removal", err, slot.slot_id, triplets=cfg.per_slot))
            continue
        # augmentations go through outpaint in groups of outpaint.batch_size (1: one at a time)
        group = max(1, int(cfg.outpaint.batch_size))
        for first in range(0, cfg.per_slot, group):
            placements = []
            for aug in range(first, min(first + group, cfg.per_slot)):
                try:
                    placements.append(place(stages, image, work, aug))
                except SampleError as err:
                    out.skipped.append(_skip(ref, "canvas", err, slot.slot_id, aug))
            if not placements:
                continue
            try:
                backgrounds = outpaint_backgrounds(stages, placements)
            except SampleError as err:
                out.skipped.extend(_skip(ref, "outpaint", err, slot.slot_id, p.aug) for p in placements)
                continue
            for p, (background, info) in zip(placements, backgrounds):
                try:
                    out.samples.append(finish_triplet(stages, image, work, p, background, info))
                except SampleError as err:
                    out.skipped.append(_skip(ref, "triplet", err, slot.slot_id, p.aug))
    return out


# ---------------------------------------------------------------------------------- worker processes

_WORKER_STAGES: Stages | None = None


def _init_worker(cfg_dict: dict, choices: dict[str, tuple[str, str]]) -> None:
    global _WORKER_STAGES
    cv2.setNumThreads(1)  # one worker = one core; parallelism comes from `workers`
    cfg = to_config(cfg_dict)
    _WORKER_STAGES = Stages(cfg, {k: BackendChoice(*v) for k, v in choices.items()})


def _work_source(ref: SourceRef) -> SourceResult:
    assert _WORKER_STAGES is not None, "worker not initialised"
    return process_source(_WORKER_STAGES, ref)


def _results(stages: Stages, refs: list[SourceRef], choices: Mapping[str, BackendChoice], workers: int) -> Iterator[SourceResult]:
    if workers <= 1 or len(refs) <= 1:
        for ref in refs:
            yield process_source(stages, ref)
        return
    ctx = multiprocessing.get_context("spawn")
    initargs = (stages.cfg.to_dict(), {k: (v.name, v.reason) for k, v in choices.items()})
    with ctx.Pool(min(workers, len(refs)), initializer=_init_worker, initargs=initargs) as pool:
        yield from pool.imap(_work_source, refs, chunksize=1)


# ----------------------------------------------------------------------------------------- the build

def dist_env() -> tuple[int, int]:
    """(rank, world_size) from RANK/WORLD_SIZE (torchrun, accelerate) or SLURM; (0, 1) otherwise."""
    for rank_key, world_key in (("RANK", "WORLD_SIZE"), ("SLURM_PROCID", "SLURM_NTASKS")):
        if world_key in os.environ:
            try:
                world = int(os.environ[world_key])
                rank = int(os.environ.get(rank_key, "0"))
            except ValueError:
                raise UserError(f"environment: {rank_key}/{world_key} must be integers") from None
            if world < 1 or not 0 <= rank < world:
                raise UserError(f"environment: {rank_key}={rank} is not in [0, {world_key}={world})")
            return rank, world
    return 0, 1


@dataclass
class BuildResult:
    out: Path
    manifest: dict[str, Any] | None
    written: int  # triplets written by this process in this run
    kept_shards: int
    written_shards: int
    seconds: float
    rank: int
    world_size: int


def check_out_dir(out: Path) -> None:
    parent = out.resolve().parent
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    if not parent.is_dir():
        raise UserError(f"--out {out}: parent folder {parent} does not exist")
    target = out if out.exists() else parent
    if not os.access(target, os.W_OK | os.X_OK):
        raise UserError(f"--out {out}: folder {target} is not writable")


def build(
    cfg: Config,
    tasks: Sequence[str],
    out: str | Path,
    overwrite: bool = False,
    log: Log = stderr_log,
    progress: bool = True,
    rank_world: tuple[int, int] | None = None,
) -> BuildResult:
    """Run (or resume) a build of ``tasks`` into ``out``. Returns what this process did."""
    t0 = time.perf_counter()
    validate_config(cfg)
    out = Path(out)
    check_out_dir(out)
    rank, world = rank_world if rank_world is not None else dist_env()
    choices = resolve_backends(cfg)
    if rank == 0:
        for stage in STAGES:
            log(choices[stage].reason)
    identity = mf.build_identity(cfg, list(tasks), world)
    out.mkdir(exist_ok=True)
    mf.prepare_output(out, identity, {"tasks": list(tasks), "world_size": world}, overwrite, rank, log)
    failed_marker = mf.state_dir(out) / f"rank-{rank:03d}.failed"
    failed_marker.unlink(missing_ok=True)
    try:
        return _build_rank(cfg, tasks, out, choices, identity, rank, world, log, progress, t0)
    except BaseException as err:
        if world > 1:  # tell rank 0, which is waiting for this rank's shards
            failed_marker.write_text(f"{type(err).__name__}: {err}\n")
        raise


def _build_rank(cfg: Config, tasks: Sequence[str], out: Path, choices: Mapping[str, BackendChoice], identity: str,
                rank: int, world: int, log: Log, progress: bool, t0: float) -> BuildResult:
    """Plan, keep complete shards, write the pending ones of this rank; rank 0 merges the manifest."""
    previous_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # workers = cores: keeps one-process numbers honest and lets workers scale
    try:
        stages = Stages(cfg, choices)
        plan = make_plan(cfg, stages, tasks, world)
        mine = [s for s in plan.shards if s.rank == rank]
        pending: list[ShardPlan] = []
        kept = 0
        own_records: dict[str, dict[str, Any]] = {}
        for shard in mine:
            (out / (shard.name + TMP_SUFFIX)).unlink(missing_ok=True)  # left by a killed run
            record = mf.shard_complete(out, shard.name)
            if record is not None:
                own_records[shard.name] = record
                kept += 1
                continue
            (out / shard.name).unlink(missing_ok=True)
            mf.record_path(out, shard.name).unlink(missing_ok=True)
            pending.append(shard)
        if kept and rank == 0:
            log(f"resuming: keeping {kept} complete shard(s) of rank {rank}, redoing {len(pending)}")
        written = _write_shards(stages, out, pending, choices, cfg.workers, progress and rank == 0, own_records)
    finally:
        cv2.setNumThreads(previous_threads)

    manifest = None
    if rank == 0:
        records = _wait_for_records(out, plan, world, own_records)
        manifest = mf.build_manifest(
            cfg, identity, list(tasks), world,
            {k: {"name": v.name, "reason": v.reason} for k, v in choices.items()},
            plan.summary(), records,
        )
        mf.write_manifest(out, manifest)
    return BuildResult(out, manifest, written, kept, len(pending), time.perf_counter() - t0, rank, world)


def _write_shards(stages: Stages, out: Path, pending: list[ShardPlan], choices: Mapping[str, BackendChoice], workers: int,
                  progress: bool, records: dict[str, dict[str, Any]]) -> int:
    """Write the pending shards in plan order; their records are added to ``records``."""
    refs = [ref for shard in pending for ref in shard.sources]
    if not refs:
        return 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(refs), unit="source", desc="datagen", file=sys.stderr, dynamic_ncols=True)
    written = 0
    results = _results(stages, refs, choices, workers)
    try:
        for shard in pending:
            skipped: list[dict[str, Any]] = []
            with ShardWriter(out / shard.name) as writer:
                for ref in shard.sources:
                    result = next(results)
                    assert result.ref == ref, "results arrive in plan order"
                    for sample in result.samples:
                        writer.write(sample)
                    skipped.extend(result.skipped)
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix(triplets=written + writer.count, refresh=False)
                info = writer.finish()
            written += info.count
            record = {"name": shard.name, "split": shard.split, "rank": shard.rank, "index": shard.index,
                      "count": info.count, "sha256": info.sha256, "bytes": info.bytes,
                      "sources": [f"{r.task}/{r.source_id}" for r in shard.sources], "skipped": skipped}
            mf.write_json_atomic(mf.record_path(out, shard.name), record)
            records[shard.name] = record
    finally:
        close = getattr(results, "close", None)
        if close is not None:
            close()
        if bar is not None:
            bar.close()
    return written


def _wait_for_records(out: Path, plan: BuildPlan, world: int, known: Mapping[str, dict[str, Any]],
                      poll_s: float = 0.2) -> list[dict[str, Any]]:
    """Rank 0: wait until every planned shard (of every rank) is complete, in plan order."""
    records: dict[str, dict[str, Any]] = dict(known)
    while True:
        for shard in plan.shards:
            if shard.name not in records:
                rec = mf.shard_complete(out, shard.name)
                if rec is not None:
                    records[shard.name] = rec
        if len(records) == len(plan.shards):
            return [records[s.name] for s in plan.shards]
        for other in range(1, world):
            marker = mf.state_dir(out) / f"rank-{other:03d}.failed"
            if marker.is_file():
                raise UserError(f"rank {other} failed ({marker.read_text().strip()}); rerun the same command to resume")
        time.sleep(poll_s)
