"""``matching.backend=sift``: OpenCV SIFT on each patch, Lowe ratio test and a mutual nearest-neighbour check."""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from slerp.features import match_descriptors, sift_features
from slerp.types import Box, Matches


class SiftMatcher:
    name: ClassVar[str] = "sift"
    priority: ClassVar[int] = 10
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "OpenCV SIFT (no weights)"

    def __init__(self, cfg: Any) -> None:
        self.ratio = float(cfg.matching.ratio)
        self.mutual = bool(cfg.matching.mutual)
        self.max_features = int(cfg.matching.max_features)
        self.min_side = int(cfg.matching.min_patch_side)

    def match(self, image_a: np.ndarray, box_a: Box, image_b: np.ndarray, box_b: Box) -> Matches:
        ax0, ay0, ax1, ay1 = box_a
        bx0, by0, bx1, by1 = box_b
        points_a, desc_a = sift_features(image_a[ay0:ay1, ax0:ax1], max_features=self.max_features, min_side=self.min_side)
        points_b, desc_b = sift_features(image_b[by0:by1, bx0:bx1], max_features=self.max_features, min_side=self.min_side)
        pairs, distances = match_descriptors(desc_a, desc_b, self.ratio, self.mutual)
        if len(pairs) == 0:
            return Matches.empty()
        pa = points_a[pairs[:, 0]].astype(np.float64) + (ax0, ay0)
        pb = points_b[pairs[:, 1]].astype(np.float64) + (bx0, by0)
        # a similarity in (0, 1]: SIFT L2 distances of unit-norm*512 descriptors lie in [0, ~512]
        return Matches(pa, pb, 1.0 / (1.0 + distances / 100.0))


BACKEND = SiftMatcher
