"""OpenCV removal: cv2.inpaint (TELEA) of the pick-object mask dilated by ``removal.dilate_px``."""
from __future__ import annotations

from typing import Any, ClassVar

import cv2
import numpy as np

from datagen.stage_types import ObjectCentricImage, RemovalResult, SlotAnnotation
from slotnet.errors import SampleError
from slotnet.imageio import dilate_mask

INPAINT_RADIUS = 3


def opencv_fill(image: np.ndarray, hole: np.ndarray) -> np.ndarray:
    """cv2.inpaint (TELEA) of ``hole`` (bool (H, W)) in RGB uint8 ``image`` (H, W, 3)."""
    return cv2.inpaint(image, hole.astype(np.uint8) * 255, INPAINT_RADIUS, cv2.INPAINT_TELEA)


class OpenCVRemoval:
    """Classical inpainting; runs anywhere, no weights."""

    name: ClassVar[str] = "opencv"
    priority: ClassVar[int] = 10
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "cv2.inpaint needs no weights"

    def __init__(self, cfg: Any) -> None:
        self.dilate_px = int(cfg["removal"]["dilate_px"])

    def remove(self, image: ObjectCentricImage, slot: SlotAnnotation, prompt: dict, seed: int) -> RemovalResult:
        """Start crop (H, W, 3) uint8: the end crop with the dilated object region inpainted."""
        if not slot.object_mask.any():
            raise SampleError(f"source {image.source_id} slot {slot.slot_id}: empty object mask, nothing to remove")
        hole = dilate_mask(slot.object_mask, self.dilate_px)
        start = opencv_fill(image.end_image, hole)
        # cv2.inpaint leaves pixels outside the hole untouched; enforce it so start == end there exactly
        start = np.where(hole[..., None], start, image.end_image)
        return RemovalResult(start, {"backend": self.name, "model": None, "dilate_px": self.dilate_px, "method": "telea"})


BACKEND = OpenCVRemoval
