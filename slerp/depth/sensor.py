"""``depth.backend=sensor``: use the scene's depth files; a missing one is an error."""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from slotnet.errors import UserError


class SensorDepth:
    name: ClassVar[str] = "sensor"
    priority: ClassVar[int] = 10
    auto: ClassVar[bool] = True
    estimated: ClassVar[bool] = False

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        missing = context.get("missing_depth_files") or []
        if missing:
            return False, f"{', '.join(missing)} does not exist"
        return True, "the scene's depth files"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg

    def estimate(self, image: np.ndarray) -> np.ndarray:
        raise UserError("depth.backend=sensor cannot estimate depth: the scene lacks a depth file")


BACKEND = SensorDepth
