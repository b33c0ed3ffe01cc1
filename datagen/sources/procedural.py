"""The embedded default source: procedurally rendered placement objects with slots, every task.

    src = ProceduralSource(cfg)                      # cfg.num_sources, cfg.source.size
    src.source_ids("egg in egg carton")             # ["egg_in_egg_carton_0000", ...]
    image = src.load("egg in egg carton", "egg_in_egg_carton_0003", seed)

Each rendering is an END image; every filled slot carries its true START image (the same scene
drawn with that slot empty), so the ``oracle`` removal backend applies.
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from datagen.render import render_task
from datagen.render.randomize import RenderRandomization
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from datagen.tasks import get_task
from slotnet.config import get_setting
from slotnet.errors import SampleError

DEFAULT_SIZE = 384
DEFAULT_NUM_SOURCES = 8
MIN_VISIBLE = 0.25  # a filled slot whose slot or object is less visible than this is not offered


class ProceduralSource:
    """Renders ``num_sources`` object-centric images per task with the procedural renderer."""

    name: ClassVar[str] = "procedural"
    priority: ClassVar[int] = 10
    auto: ClassVar[bool] = True
    oracle: ClassVar[bool] = True  # slots carry true start images

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "embedded procedural renderer (always available)"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg
        self.size = int(get_setting(cfg, "source.size", DEFAULT_SIZE))
        self.num_sources = int(get_setting(cfg, "num_sources", DEFAULT_NUM_SOURCES))
        self.randomize = RenderRandomization.from_config(cfg)

    def source_ids(self, task: str) -> list[str]:
        """``{slug}_{i:04d}`` for i < num_sources (sorted, no dots)."""
        return [self.source_id(task, i) for i in range(self.num_sources)]

    def source_id(self, task: str, index: int) -> str:
        """Item ``index`` of ``task``: ``{slug}_{index:04d}``."""
        return f"{get_task(task).slug}_{index:04d}"

    def load(self, task: str, source_id: str, seed: int) -> ObjectCentricImage:
        """Render source ``source_id`` of ``task`` with ``seed`` (deterministic).

        Returns the END image (H, W, 3) uint8 with long side ``source.size``, the foreground alpha
        (H, W) float32, and one :class:`SlotAnnotation` per filled slot (slot mask, object mask,
        oracle start image and its alpha). Raises :class:`SampleError` for a bad id or render.
        """
        spec = get_task(task)
        prefix = f"{spec.slug}_"
        if not source_id.startswith(prefix) or not source_id[len(prefix):].isdigit():
            raise SampleError(f"source {source_id!r} is not a procedural source of task {spec.name!r} (expected {prefix}NNNN)")
        try:
            result = render_task(spec, self.size, int(seed), self.randomize)
        except Exception as err:  # a renderer bug on one draw must not stop a whole build
            raise SampleError(f"source {source_id}: procedural render failed ({type(err).__name__}: {err})") from err
        slots = []
        for slot_id in sorted(result.start_images):
            slot_mask, object_mask = result.slot_masks[slot_id], result.object_masks[slot_id]
            if not slot_mask.any() or not object_mask.any() or result.visible_fraction.get(slot_id, 1.0) < MIN_VISIBLE:
                continue  # mostly hidden behind another object: not a usable triplet
            slots.append(SlotAnnotation(
                slot_id=int(slot_id),
                slot_mask=slot_mask,
                object_mask=object_mask,
                start_image=result.start_images[slot_id],
                object_name=result.object_names[slot_id],
                start_alpha=result.start_alphas[slot_id],
            ))
        if not slots:
            raise SampleError(f"source {source_id}: the render has no visible filled slot")
        params: dict[str, Any] = dict(result.params)
        params["source_id"] = source_id
        params["empty_slots"] = [s for s in sorted(result.slot_masks) if s not in result.start_images]
        params["offered_slots"] = [s.slot_id for s in slots]
        return ObjectCentricImage(
            source_id=source_id,
            task=spec.name,
            end_image=result.end_image,
            foreground_alpha=result.alpha.astype(np.float32, copy=False),
            slots=slots,
            params=params,
        )


BACKEND = ProceduralSource
