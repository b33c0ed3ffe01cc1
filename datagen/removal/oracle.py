"""Oracle removal: the source's true start image (the procedural renderer draws each filled slot empty)."""
from __future__ import annotations

from typing import Any, ClassVar

from datagen.stage_types import ObjectCentricImage, RemovalResult, SlotAnnotation
from slotnet.errors import SampleError


class OracleRemoval:
    """Returns ``slot.start_image``; only offered when the source says it has oracle starts."""

    name: ClassVar[str] = "oracle"
    priority: ClassVar[int] = 1000
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        if context.get("oracle"):
            return True, f"source {context.get('source', '?')} renders the true start images"
        return False, f"source {context.get('source', '?')} has no true start images (photos)"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg

    def remove(self, image: ObjectCentricImage, slot: SlotAnnotation, prompt: dict, seed: int) -> RemovalResult:
        """Start crop (H, W, 3) uint8 = the renderer's image of ``image`` with ``slot`` empty."""
        start = slot.start_image
        if start is None:
            raise SampleError(f"source {image.source_id} slot {slot.slot_id}: no start_image for oracle removal")
        if start.shape != image.end_image.shape:
            raise SampleError(
                f"source {image.source_id} slot {slot.slot_id}: start_image {start.shape} != end_image {image.end_image.shape}"
            )
        return RemovalResult(start, {"backend": self.name, "model": None})


BACKEND = OracleRemoval
