"""``matching.backend=efficientloftr``: transformers ``EfficientLoFTRForKeypointMatching`` (detector-free
dense matching) from ``matching.efficientloftr_model``."""
from __future__ import annotations

from typing import Any, ClassVar

from slerp.hf import local_model_dir
from slerp.matching.learned import LearnedMatcher


class EfficientLoftrMatcher(LearnedMatcher):
    name: ClassVar[str] = "efficientloftr"
    priority: ClassVar[int] = 90
    auto: ClassVar[bool] = True
    model_class = "EfficientLoFTRForKeypointMatching"
    model_key = "efficientloftr_model"

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return local_model_dir(cfg.matching.efficientloftr_model, "matching.efficientloftr_model")


BACKEND = EfficientLoftrMatcher
