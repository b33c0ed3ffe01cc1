"""``depth.backend=depth_anything``: monocular depth for frames without a depth file, through
transformers ``AutoModelForDepthEstimation`` (Depth Anything, ZoeDepth, DPT) from ``depth.model``.

A metric model's output (ZoeDepth, GLPN, Depth Anything with ``depth_estimation_type="metric"``)
is taken as metres (times ``depth.scale_m``); a relative one (Depth Anything's default, DPT)
predicts inverse depth up to scale, so depth = ``depth.scale_m`` / prediction, and predictions
below 1e-3 of the image's largest get 0 (no depth). Either way the result says that its scale is
estimated. The prediction is resized to the image
with ``torch.nn.functional.interpolate`` (the processors' post-processing needs torchvision).
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from slerp.hf import local_model_dir
from slotnet.errors import UserError

RELATIVE_FLOOR = 1e-3  # relative predictions below this share of the image's largest have no usable depth
METRIC_TYPES = {"zoedepth", "glpn"}
RELATIVE_TYPES = {"dpt"}


def is_relative(config: Any) -> bool:
    """True when the model predicts relative inverse depth, False when it predicts metres (DPT has no
    ``depth_estimation_type`` and is relative; Depth Anything's default is ``"relative"``)."""
    model_type = str(getattr(config, "model_type", ""))
    if model_type in METRIC_TYPES:
        return False
    if model_type in RELATIVE_TYPES:
        return True
    return str(getattr(config, "depth_estimation_type", "relative")) == "relative"


def prediction_to_metres(prediction: np.ndarray, relative: bool, scale_m: float) -> np.ndarray:
    """float (H, W) model output -> metres float32 (H, W), 0 = no depth (see the module docstring)."""
    prediction = np.nan_to_num(prediction.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    if not relative:
        return np.clip(prediction * scale_m, 0.0, None).astype(np.float32)
    floor = RELATIVE_FLOOR * float(prediction.max()) if prediction.size else 0.0
    valid = prediction > max(floor, 1e-12)
    metres = np.zeros(prediction.shape, np.float32)
    metres[valid] = (scale_m / prediction[valid]).astype(np.float32)
    return metres


class DepthAnythingDepth:
    name: ClassVar[str] = "depth_anything"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True
    estimated: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return local_model_dir(cfg.depth.model, "depth.model", context)

    def __init__(self, cfg: Any) -> None:
        from transformers import AutoImageProcessor, AutoModelForDepthEstimation

        from slerp.hf import model_path, torch_device

        self.device = torch_device(cfg)
        path = model_path(cfg.depth.model, "depth.model")
        self.processor = AutoImageProcessor.from_pretrained(path)
        self.model = AutoModelForDepthEstimation.from_pretrained(path).to(self.device).eval()
        self.relative = is_relative(self.model.config)
        self.scale = float(cfg.depth.scale_m)
        if not self.scale > 0:
            raise UserError(f"depth.scale_m={cfg.depth.scale_m}: must be > 0")

    def estimate(self, image: np.ndarray) -> np.ndarray:
        """RGB uint8 (H, W, 3) -> depth float32 (H, W) metres (scale estimated)."""
        import torch

        inputs = self.processor(images=image, return_tensors="pt")
        with torch.inference_mode():
            predicted = self.model(pixel_values=inputs["pixel_values"].to(self.device)).predicted_depth  # (1, h, w)
        resized = torch.nn.functional.interpolate(predicted[:, None].float(), size=image.shape[:2], mode="bilinear",
                                                  align_corners=False)[0, 0].cpu().numpy()
        return prediction_to_metres(resized, self.relative, self.scale)


BACKEND = DepthAnythingDepth
