"""Data types passed between datagen stages: source -> removal -> prompt -> canvas/outpaint -> shard.

Images are RGB ``uint8`` (H, W, 3); masks are ``bool`` (H, W); alpha is ``float32`` (H, W) in [0, 1].

Each stage's backend satisfies the stage Protocol (``Source``, ``Removal``, ``PromptGenerator``,
``Outpainter``). A backend may also offer an optional method, declared as its own runtime-checkable
Protocol (``IndexedSource``, ``BatchRemoval``, ``BatchOutpainter``, ``BackgroundPainter``); the pipeline tests for it with
``isinstance`` and falls back to the required method when it is absent.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, Sequence, runtime_checkable

import numpy as np


@dataclass
class SlotAnnotation:
    """One FILLED slot of an object-centric image: a candidate for removal.

    ``slot_mask`` is the slot region as seen when it is empty (the cavity or seat), not the pick
    object's mask. ``object_mask`` is the pick object sitting in this slot, in the end image.
    ``start_image`` is the true image with this slot emptied when the source knows it (procedural
    renderer: oracle removal); photo sources leave it ``None`` and a removal backend makes it.
    """

    slot_id: int
    slot_mask: np.ndarray
    object_mask: np.ndarray
    start_image: np.ndarray | None = None
    object_name: str = ""
    # float32 (H, W) foreground alpha of ``start_image`` when it differs from the image's
    # ``foreground_alpha`` (a pick object that stuck out past the placement object, e.g. bread above a
    # toaster or a pen above a cup: without it that area is background in START). None: the same.
    start_alpha: np.ndarray | None = None


@dataclass
class ObjectCentricImage:
    """A photo or rendering of one placement object with some slots filled (the END image).

    ``foreground_alpha`` marks what is pasted onto the canvas (placement object, contents, contact
    shadow); the rest is background the outpainter replaces. Photos use all ones (the whole crop).
    ``source_id`` is unique within a build and contains no dots (it prefixes sample keys).
    """

    source_id: str
    task: str
    end_image: np.ndarray
    foreground_alpha: np.ndarray
    slots: list[SlotAnnotation]
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def size(self) -> tuple[int, int]:
        """(height, width)."""
        return self.end_image.shape[0], self.end_image.shape[1]


class Source(Protocol):
    """A source of object-centric images for one or more tasks.

    ``oracle`` (class attribute): the slots carry true start images (a renderer); a source that does
    not set it is treated as a photo source (False), so ``auto`` picks a real removal backend.
    """

    name: ClassVar[str]
    oracle: ClassVar[bool]

    def source_ids(self, task: str) -> list[str]:
        """Deterministic, sorted list of the source ids this source provides for ``task``."""
        ...

    def load(self, task: str, source_id: str, seed: int) -> ObjectCentricImage:
        """Load or render one source. Raises ``SampleError`` for a bad item (skipped and counted)."""
        ...


@runtime_checkable
class IndexedSource(Protocol):
    """Optional: a source whose ids are numbered items of a task (the renderers), so ``source.mix`` can
    give item ``index`` to it."""

    def source_id(self, task: str, index: int) -> str:
        """The id of item ``index`` of ``task`` (``source_ids(task)`` are those of 0 .. num_sources - 1)."""
        ...


@dataclass
class RemovalResult:
    start_image: np.ndarray  # object-centric crop with the slot emptied, same size as the end image
    info: dict[str, Any] = field(default_factory=dict)  # backend name, model id, fallback used, ...


# one removal unit: the end image, the slot to empty, the scene prompt, the unit's seed
RemovalUnit = tuple[ObjectCentricImage, SlotAnnotation, dict[str, str], int]


class Removal(Protocol):
    name: ClassVar[str]

    def remove(self, image: ObjectCentricImage, slot: SlotAnnotation, prompt: dict[str, str], seed: int) -> RemovalResult:
        """The start image of one unit (same size as ``image.end_image``). ``SampleError``: skip the slot."""
        ...


@runtime_checkable
class BatchRemoval(Protocol):
    """Optional: several units in one call (``removal.batch_size`` of them, e.g. one diffusion batch)."""

    def remove_batch(self, units: Sequence[RemovalUnit]) -> list[RemovalResult]:
        """One result per unit, in order, each equal to ``remove(*unit)``. A ``SampleError`` fails the
        whole group; the pipeline then retries its units one by one with ``remove``."""
        ...


PROMPT_KEYS = ("top", "bottom", "style", "objects", "background")


@dataclass
class PromptResult:
    prompt: dict[str, str]  # exactly the keys of PROMPT_KEYS
    info: dict[str, Any] = field(default_factory=dict)  # backend, model id, attempts, fallback


class PromptGenerator(Protocol):
    name: ClassVar[str]

    def generate(self, task: str, seed: int) -> PromptResult:
        ...


# one outpaint unit: (S, S, 3) uint8 canvas with the placed end crop, (S, S) float32 alpha of what to
# keep, the scene prompt, the unit's seed
OutpaintUnit = tuple[np.ndarray, np.ndarray, dict[str, str], int]


class Outpainter(Protocol):
    name: ClassVar[str]

    def outpaint(self, canvas_end: np.ndarray, canvas_alpha: np.ndarray, prompt: dict[str, str],
                 seed: int) -> tuple[np.ndarray, dict[str, Any]]:
        """Fill the background around the placed object.

        ``canvas_end``: (S, S, 3) canvas with the placed end crop (background pixels undefined);
        ``canvas_alpha``: (S, S) float alpha of the placed foreground. Returns the full (S, S, 3)
        end image and an info dict. The pipeline composites the start crop on the same background,
        so start and end backgrounds are pixel-identical.
        """
        ...


@runtime_checkable
class BatchOutpainter(Protocol):
    """Optional: several canvases of one size in one call (used when ``outpaint.batch_size`` > 1)."""

    def outpaint_batch(self, units: Sequence[OutpaintUnit]) -> list[tuple[np.ndarray, dict[str, Any]]]:
        """One ``outpaint(*unit)`` result per unit, in order."""
        ...


@runtime_checkable
class BackgroundPainter(Protocol):
    """Optional, and preferred over ``outpaint`` when present: paint the background alone.

    The pipeline then composites both END and START on it, so an object that sticks out past the
    placement object in END only leaves no trace in START.
    """

    def background(self, size: int, canvas_alpha: np.ndarray | None, prompt: dict[str, str],
                   seed: int, alpha_box: tuple[int, int, int, int] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """(size, size, 3) uint8 background (nothing of the foreground) and its parameters (a JSON-able
        dict recorded as ``outpaint.params``). ``canvas_alpha`` (size, size) float32 is where the
        foreground will be pasted (zero outside ``alpha_box`` (x0, y0, x1, y1), when given); the
        array is reused after the call, so do not keep it."""
        ...
