"""``track.backend=sam2``: transformers ``Sam2VideoModel`` (``track.model``) follows the start object from
the start frame to the end frame of the human video, as the paper tracks it (SAM2)."""
from __future__ import annotations

from typing import Any, ClassVar

import cv2
import numpy as np

from slerp.hf import local_model_dir
from slerp.track import Track

OBJECT_ID = 1


def frame_indices(start_frame: int, end_frame: int, count: int) -> list[int]:
    """At most ``count`` (>= 2) frames evenly spaced from ``start_frame`` to ``end_frame``, both included."""
    span = end_frame - start_frame
    steps = max(1, min(count - 1, span))
    return sorted({start_frame + round(k * span / steps) for k in range(steps + 1)})


class Sam2Tracker:
    name: ClassVar[str] = "sam2"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return local_model_dir(cfg.track.model, "track.model", context)

    def __init__(self, cfg: Any) -> None:
        from slerp.sam2_video import Sam2Video

        self.sam2 = Sam2Video(cfg, cfg.track.model, "track.model")
        self.frames = max(2, int(cfg.track.frames))
        self.min_score = float(cfg.track.min_score)

    def track(self, video: Any, start_frame: int, end_frame: int, start_object: np.ndarray, end_object: np.ndarray) -> Track:
        shape = tuple(video.shape)
        indices = frame_indices(start_frame, end_frame, self.frames)
        frames = [video.rgb[k] for k in indices]
        prompt = cv2.resize(start_object.astype(np.uint8), frames[0].shape[1::-1], interpolation=cv2.INTER_NEAREST) > 0
        found = self.sam2.propagate(frames, {OBJECT_ID: prompt}, shape)  # type: ignore[arg-type]
        if OBJECT_ID not in found:
            return Track(None, notes=["track sam2: the start-object mask is empty"])
        mask, score = found[OBJECT_ID]
        note = f"track sam2: frames {indices[0]}..{indices[-1]} ({len(indices)}), object score {score:.3f}, {int(mask.sum())} px"
        if score < self.min_score or not mask.any():
            return Track(None, score=score, notes=[note + f": not used (score under {self.min_score} or empty)"])
        return Track(mask, score=score, notes=[note])


BACKEND = Sam2Tracker
