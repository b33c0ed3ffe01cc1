"""Shared code of the transformers keypoint matchers (LightGlue, EfficientLoFTR).

Both patches are letterboxed (scaled to ``matching.patch_side`` on their longer side, padded right
and bottom) into one square, the pair goes through the model's image processor and forward pass,
and the processor's ``post_process_keypoint_matching`` gives the matches. It rounds keypoints to
integers of the target size, so the target size passed is 16x the square: matches keep 1/16 px.
"""
from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from slerp.types import Box, Matches

SUBPIXEL = 16


def letterbox(patch: np.ndarray, side: int) -> tuple[np.ndarray, float]:
    """RGB (h, w, 3) -> (RGB (side, side, 3) with the patch scaled into its top-left corner, scale)."""
    h, w = patch.shape[:2]
    scale = side / max(h, w)
    interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(patch, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=interpolation)
    square = np.zeros((side, side, 3), np.uint8)
    square[:resized.shape[0], :resized.shape[1]] = resized
    return square, scale


class LearnedMatcher:
    """Subclasses set ``model_class`` (a transformers class name) and ``model_key`` (the config key)."""

    model_class: str = ""
    model_key: str = ""

    def __init__(self, cfg: Any) -> None:
        import transformers

        from slerp.hf import torch_device

        path = str(cfg.matching[self.model_key])
        self.device = torch_device(cfg)
        self.processor = transformers.AutoImageProcessor.from_pretrained(path)
        self.model = getattr(transformers, self.model_class).from_pretrained(path).to(self.device).eval()
        self.side = int(cfg.matching.patch_side)
        self.threshold = float(cfg.matching.learned_threshold)

    def match(self, image_a: np.ndarray, box_a: Box, image_b: np.ndarray, box_b: Box) -> Matches:
        import torch

        crops, scales = [], []
        for image, (x0, y0, x1, y1) in ((image_a, box_a), (image_b, box_b)):
            square, scale = letterbox(image[y0:y1, x0:x1], self.side)
            crops.append(square)
            scales.append(scale)
        inputs = self.processor([crops], return_tensors="pt", size={"height": self.side, "width": self.side})
        inputs = {k: v.to(self.device) for k, v in inputs.items()}
        with torch.inference_mode():
            outputs = self.model(**inputs)
        big = self.side * SUBPIXEL
        result = self.processor.post_process_keypoint_matching(outputs, [[(big, big), (big, big)]], threshold=self.threshold)[0]
        kp0 = result["keypoints0"].cpu().numpy().astype(np.float64) / SUBPIXEL / scales[0]
        kp1 = result["keypoints1"].cpu().numpy().astype(np.float64) / SUBPIXEL / scales[1]
        scores = result["matching_scores"].float().cpu().numpy().astype(np.float64)
        # matches on the padding fall outside the patch
        keep = ((kp0[:, 0] < box_a[2] - box_a[0]) & (kp0[:, 1] < box_a[3] - box_a[1])
                & (kp1[:, 0] < box_b[2] - box_b[0]) & (kp1[:, 1] < box_b[3] - box_b[1]))
        return Matches(kp0[keep] + (box_a[0], box_a[1]), kp1[keep] + (box_b[0], box_b[1]), scores[keep])
