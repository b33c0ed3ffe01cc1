"""Shared code of the transformers keypoint matchers (LightGlue, EfficientLoFTR).

Both patches are letterboxed (scaled to ``matching.patch_side`` on their longer side, padded right
and bottom by edge replication, so the padding adds no edge for a detector to fire on) into one
square; the pair goes through the model's image processor (grayscale, /255) and the subclass's
:meth:`LearnedMatcher.canvas_matches`, which returns matches in canvas pixels, sub-pixel. The
processors' ``post_process_keypoint_matching`` is not used: it truncates keypoints to integers,
and EfficientLoFTR's pairs two different matches (see ``efficientloftr.py``). Canvas points on the
padding are dropped; the rest map back to full-image pixels with pixel centres at integers.
"""
from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from slerp.types import Box, Matches


def letterbox(patch: np.ndarray, side: int) -> tuple[np.ndarray, tuple[float, float], tuple[int, int]]:
    """RGB (h, w, 3) -> (RGB (side, side, 3) with the patch scaled into its top-left corner, (sx, sy), (w', h')).

    (sx, sy) are the per-axis scales of the resized patch (w', h') = (round(w * s), round(h * s)).
    """
    h, w = patch.shape[:2]
    scale = side / max(h, w)
    new_w, new_h = min(side, max(1, round(w * scale))), min(side, max(1, round(h * scale)))
    interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(np.ascontiguousarray(patch), (new_w, new_h), interpolation=interpolation)
    square = cv2.copyMakeBorder(resized, 0, side - new_h, 0, side - new_w, cv2.BORDER_REPLICATE)
    return square, (new_w / w, new_h / h), (new_w, new_h)


def canvas_to_full(points: np.ndarray, scale: tuple[float, float], box: Box) -> np.ndarray:
    """Canvas pixels (N, 2) of a letterboxed patch -> full-image pixels (N, 2) float64 (pixel centres at integers)."""
    points = np.asarray(points, np.float64).reshape(-1, 2)
    return np.stack([(points[:, 0] + 0.5) / scale[0] - 0.5 + box[0], (points[:, 1] + 0.5) / scale[1] - 0.5 + box[1]], axis=1)


def on_patch(points: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """bool (N,): canvas points (N, 2) on the resized patch of (w', h') pixels, not on its padding."""
    return (points[:, 0] >= 0) & (points[:, 0] <= size[0] - 1) & (points[:, 1] >= 0) & (points[:, 1] <= size[1] - 1)


class LearnedMatcher:
    """Subclasses set ``model_class`` (a transformers class name) and ``model_key`` (the config key) and
    implement :meth:`canvas_matches`."""

    model_class: str = ""
    model_key: str = ""

    def __init__(self, cfg: Any) -> None:
        import transformers

        from slerp.hf import model_path, torch_device

        path = model_path(cfg.matching[self.model_key], f"matching.{self.model_key}")
        self.device = torch_device(cfg)
        self.processor = transformers.AutoImageProcessor.from_pretrained(path)
        self.model = getattr(transformers, self.model_class).from_pretrained(path).to(self.device).eval()
        self.side = int(cfg.matching.patch_side)
        self.threshold = float(cfg.matching.learned_threshold)

    def canvas_matches(self, pixel_values: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(1, 2, 3, side, side) -> canvas pixels of image 0 (M, 2), of image 1 (M, 2), scores (M,), float64."""
        raise NotImplementedError

    def match(self, image_a: np.ndarray, box_a: Box, image_b: np.ndarray, box_b: Box) -> Matches:
        crops, scales, sizes = [], [], []
        for image, (x0, y0, x1, y1) in ((image_a, box_a), (image_b, box_b)):
            if x1 - x0 < 2 or y1 - y0 < 2:
                return Matches.empty()
            square, scale, size = letterbox(image[y0:y1, x0:x1], self.side)
            crops.append(square)
            scales.append(scale)
            sizes.append(size)
        inputs = self.processor([crops], return_tensors="pt", size={"height": self.side, "width": self.side})
        points_a, points_b, scores = self.canvas_matches(inputs["pixel_values"].to(self.device))
        keep = (scores > self.threshold) & on_patch(points_a, sizes[0]) & on_patch(points_b, sizes[1])
        return Matches(canvas_to_full(points_a[keep], scales[0], box_a), canvas_to_full(points_b[keep], scales[1], box_b),
                       scores[keep])
