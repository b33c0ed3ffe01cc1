"""``depth.backend=depth_anything``: monocular depth for frames without a depth file, through
transformers ``AutoModelForDepthEstimation`` (Depth Anything, ZoeDepth, DPT) from ``depth.model``.

A ``metric`` model's output is taken as metres (times ``depth.scale_m``); a ``relative`` one (Depth
Anything's default) predicts inverse depth up to scale, so depth = ``depth.scale_m`` / prediction.
Either way the result says that its scale is estimated. The prediction is resized to the image
with ``torch.nn.functional.interpolate`` (the processors' post-processing needs torchvision).
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from slerp.hf import local_model_dir


class DepthAnythingDepth:
    name: ClassVar[str] = "depth_anything"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True
    estimated: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return local_model_dir(cfg.depth.model, "depth.model")

    def __init__(self, cfg: Any) -> None:
        from transformers import AutoImageProcessor, AutoModelForDepthEstimation

        from slerp.hf import torch_device

        self.device = torch_device(cfg)
        self.processor = AutoImageProcessor.from_pretrained(str(cfg.depth.model))
        self.model = AutoModelForDepthEstimation.from_pretrained(str(cfg.depth.model)).to(self.device).eval()
        self.kind = str(getattr(self.model.config, "depth_estimation_type", "metric"))
        self.scale = float(cfg.depth.scale_m)

    def estimate(self, image: np.ndarray) -> np.ndarray:
        """RGB uint8 (H, W, 3) -> depth float32 (H, W) metres (scale estimated)."""
        import torch

        inputs = self.processor(images=image, return_tensors="pt")
        with torch.inference_mode():
            predicted = self.model(pixel_values=inputs["pixel_values"].to(self.device)).predicted_depth  # (1, h, w)
        resized = torch.nn.functional.interpolate(predicted[:, None].float(), size=image.shape[:2], mode="bilinear",
                                                  align_corners=False)[0, 0].cpu().numpy()
        if self.kind == "relative":
            return (self.scale / np.maximum(resized, 1e-6)).astype(np.float32)
        return (np.maximum(resized, 0.0) * self.scale).astype(np.float32)


BACKEND = DepthAnythingDepth
