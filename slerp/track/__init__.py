"""Following the object through the human video, between the demonstration's start and end frames.

A tracker (``track.backend``) is given the reduced video (:class:`slerp.video_demo.VideoFrames`),
the chosen frames and the start-object mask, and returns a :class:`Track`: the object's mask on the
end frame when it can follow the object there (None: the depth and colour change of
:mod:`slerp.demonstration` stands), and the frames where it left its start place and arrived.

* ``classical`` (no weights): the change maps of the quarter-resolution frames against the start
  frame (:func:`slerp.video_demo.follow_object`) say when the start place changed and when the
  region the object came to stopped changing; it gives no mask of its own.
* ``sam2``: transformers ``Sam2VideoModel`` (``track.model``) prompted with the start-object
  mask on the start frame and run over up to ``track.frames`` frames from the start to the end
  frame: its mask on the end frame is the end object, as the paper does.

``auto`` takes ``sam2`` only when ``track.model`` is a local folder (or a cached hub id), and
says so; else ``classical``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from slotnet.registry import BackendRegistry

TRACK = BackendRegistry(
    "track",
    {
        "classical": "slerp.track.classical",  # change maps of the reduced frames (no weights)
        "sam2": "slerp.track.sam2",  # transformers Sam2VideoModel from the start frame to the end frame
    },
)


@dataclass
class Track:
    end_mask: np.ndarray | None  # bool (H, W) on the end frame, None when the tracker gives no mask
    left_frame: int | None = None
    arrived_frame: int | None = None
    score: float | None = None
    notes: list[str] = field(default_factory=list)
    consistent: bool | None = None  # left before it arrived (trackers that follow the change maps)


class Tracker(Protocol):
    name: str

    def track(self, video: Any, start_frame: int, end_frame: int, start_object: np.ndarray,
              end_object: np.ndarray) -> Track:
        """``video``: :class:`slerp.video_demo.VideoFrames`; the masks are full-resolution bool (H, W)."""
        ...


_TRACKERS: dict[tuple[str, ...], Any] = {}


def tracker_for(cfg: Any) -> tuple[Any, str]:
    """(the tracker ``track.backend`` resolves to, the reason); one per backend and ``track`` settings, so a
    learned model is loaded once per process."""
    name, reason = TRACK.resolve(str(cfg.track.backend), cfg)
    key = (name, *(str(cfg.track[k]) for k in ("model", "frames", "min_score")))
    if key not in _TRACKERS:
        _TRACKERS[key] = TRACK.create(name, cfg)
    return _TRACKERS[key], reason
