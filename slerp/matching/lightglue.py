"""``matching.backend=lightglue``: transformers ``LightGlueForKeypointMatching`` (SuperPoint keypoints +
LightGlue matching; a LightGlue checkpoint holds its SuperPoint) from ``matching.lightglue_model``."""
from __future__ import annotations

from typing import Any, ClassVar

from slerp.hf import local_model_dir
from slerp.matching.learned import LearnedMatcher


class LightGlueMatcher(LearnedMatcher):
    name: ClassVar[str] = "lightglue"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True
    model_class = "LightGlueForKeypointMatching"
    model_key = "lightglue_model"

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return local_model_dir(cfg.matching.lightglue_model, "matching.lightglue_model")


BACKEND = LightGlueMatcher
