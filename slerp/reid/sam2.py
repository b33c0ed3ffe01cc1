"""``reid.backend=sam2``: the paper's two-frame video {human_start, robot} through transformers
``Sam2VideoModel`` (from ``reid.model``, run by :class:`slerp.sam2_video.Sam2Video`).

Frame 0 is human_start with the object mask (object id 1) and the slot mask (object id 2) as mask
prompts; SAM2 propagates both to frame 1, the robot view.
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from slerp.hf import local_model_dir
from slerp.types import Reidentification

OBJECT_ID, SLOT_ID = 1, 2


class Sam2Reid:
    name: ClassVar[str] = "sam2"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return local_model_dir(cfg.reid.model, "reid.model", context)

    def __init__(self, cfg: Any) -> None:
        from slerp.sam2_video import Sam2Video

        self.sam2 = Sam2Video(cfg, cfg.reid.model, "reid.model")

    def reidentify(self, human_image: np.ndarray, human_object_mask: np.ndarray, human_slot_mask: np.ndarray,
                   robot_image: np.ndarray) -> Reidentification:
        shape = robot_image.shape[:2]
        notes = [f"{what}: the human mask is empty" for what, mask in (("object", human_object_mask), ("slot", human_slot_mask))
                 if not mask.any()]
        found = self.sam2.propagate([human_image, robot_image], {OBJECT_ID: human_object_mask, SLOT_ID: human_slot_mask}, shape)
        masks = {obj_id: np.zeros(shape, bool) for obj_id in (OBJECT_ID, SLOT_ID)}
        scores = {OBJECT_ID: 0.0, SLOT_ID: 0.0}
        for obj_id, (mask, score) in found.items():
            masks[obj_id], scores[obj_id] = mask, score
            notes.append(f"{'object' if obj_id == OBJECT_ID else 'slot'}: SAM2 object score {score:.3f}, {int(mask.sum())} px")
        return Reidentification(masks[OBJECT_ID], masks[SLOT_ID], scores[OBJECT_ID], scores[SLOT_ID], notes)


BACKEND = Sam2Reid
