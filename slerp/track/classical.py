"""``track.backend=classical``: when the object left its start place and arrived, from the change maps of
the video's quarter-resolution frames (:func:`slerp.video_demo.follow_object`); no mask of its own."""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from slerp.track import Track


class ClassicalTracker:
    name: ClassVar[str] = "classical"
    priority: ClassVar[int] = 10
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "change maps of the reduced video frames (no weights)"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg

    def track(self, video: Any, start_frame: int, end_frame: int, start_object: np.ndarray, end_object: np.ndarray) -> Track:
        from slerp.video_demo import VideoChoice, follow_object

        choice = VideoChoice(start_frame, end_frame, len(video.grays), [], np.zeros(0), np.zeros(0), video)
        followed = follow_object(video.grays, video.depths, choice, start_object, end_object, self.cfg)
        note = (f"track classical: left at frame {followed['left_frame']}, arrived at frame {followed['arrived_frame']}"
                f"{'' if followed['consistent'] else ' (inconsistent: not left before it arrived)'}")
        return Track(None, followed["left_frame"], followed["arrived_frame"], None, [note], followed["consistent"])


BACKEND = ClassicalTracker
