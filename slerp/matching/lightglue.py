"""``matching.backend=lightglue``: transformers ``LightGlueForKeypointMatching`` (SuperPoint keypoints +
LightGlue matching; a LightGlue checkpoint holds its SuperPoint) from ``matching.lightglue_model``.

The model's raw output is read directly: image 0's keypoints with a partner (``matches[0, 0]``,
-1 = none) in image 1, both valid in ``mask``; keypoints are relative to the canvas, so they keep
the sub-pixel position the letterbox resize gives when mapped back to full-image pixels.
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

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
        return local_model_dir(cfg.matching.lightglue_model, "matching.lightglue_model", context)

    def canvas_matches(self, pixel_values: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        import torch

        with torch.inference_mode():
            out = self.model(pixel_values=pixel_values)
        height, width = pixel_values.shape[-2:]
        keypoints = out.keypoints[0].double().cpu().numpy() * np.array([width, height], np.float64)  # (2, N, 2) canvas px
        valid = out.mask[0].cpu().numpy() > 0  # (2, N)
        partners = out.matches[0, 0].cpu().numpy()  # (N,) index into image 1's keypoints, -1 = none
        scores = out.matching_scores[0, 0].double().cpu().numpy()
        index = np.flatnonzero(valid[0] & (partners > -1) & (partners < valid.shape[1]))
        partner = partners[index]
        keep = valid[1][partner]
        index, partner = index[keep], partner[keep]
        return keypoints[0][index], keypoints[1][partner], scores[index]


BACKEND = LightGlueMatcher
