"""``slots.backend=dinov2``: similar empty slots by DINOv2 patch features (transformers ``Dinov2Model``
from ``slots.model``).

The robot image is resized (long side ``slots.dinov2_side``, a multiple of the patch size) and
normalised with the ImageNet mean/std; the patch features (CLS token dropped) are L2-normalised. The
demonstrated slot's feature is the mask-weighted mean over its patches; every window of the slot's
size on the patch grid gets the cosine similarity of its mean feature to it. Peaks of that map above
``slots.dinov2_threshold`` (greedy NMS, shared with ``ncc``), each placed to the pixel by the slot's
own template within one patch, are the similar slots: the demonstrated slot's mask moved there.
(The paper proposes candidates with SAM; the sliding window stands in.)
"""
from __future__ import annotations

from typing import Any, ClassVar

import cv2
import numpy as np

from slerp.hf import local_model_dir
from slerp.similar.ncc import candidates_from_peaks, nms_peaks
from slerp.types import SlotCandidate, mask_box

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], np.float32)


def window_means(features: np.ndarray, height: int, width: int) -> np.ndarray:
    """(gh, gw, C) -> (gh - height + 1, gw - width + 1, C): mean feature of every (height x width) window, by its top-left cell."""
    gh, gw, _ = features.shape
    integral = np.zeros((gh + 1, gw + 1, features.shape[2]), np.float64)
    integral[1:, 1:] = features.cumsum(0).cumsum(1)
    total = (integral[height:, width:] - integral[:-height or None, width:] - integral[height:, :-width or None]
             + integral[:-height or None, :-width or None])
    return (total / (height * width)).astype(np.float32)


def refine_ncc(gray: np.ndarray, template: np.ndarray, x: int, y: int, reach: int) -> tuple[int, int]:
    """The top-left corner within ``reach`` px of (x, y) where ``template`` correlates best with ``gray``."""
    th, tw = template.shape
    xa, ya = max(0, x - reach), max(0, y - reach)
    xb, yb = min(gray.shape[1], x + reach + tw), min(gray.shape[0], y + reach + th)
    region = gray[ya:yb, xa:xb]
    if region.shape[0] < th or region.shape[1] < tw or template.std() < 1e-3:
        return x, y
    _, _, _, (bx, by) = cv2.minMaxLoc(cv2.matchTemplate(region, template, cv2.TM_CCOEFF_NORMED))
    return xa + bx, ya + by


class Dinov2Slots:
    name: ClassVar[str] = "dinov2"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return local_model_dir(cfg.slots.model, "slots.model", context)

    def __init__(self, cfg: Any) -> None:
        from transformers import Dinov2Model

        from slerp.hf import model_path, torch_device

        self.cfg = cfg.slots
        self.device = torch_device(cfg)
        self.model = Dinov2Model.from_pretrained(model_path(cfg.slots.model, "slots.model")).to(self.device).eval()
        self.patch = int(self.model.config.patch_size)

    def features(self, image: np.ndarray) -> np.ndarray:
        """RGB uint8 (H, W, 3) -> L2-normalised patch features (gh, gw, C)."""
        import torch

        h, w = image.shape[:2]
        scale = float(self.cfg.dinov2_side) / max(h, w)
        gh, gw = max(1, round(h * scale / self.patch)), max(1, round(w * scale / self.patch))
        resized = cv2.resize(image, (gw * self.patch, gh * self.patch), interpolation=cv2.INTER_AREA)
        pixels = (resized.astype(np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD
        tensor = torch.from_numpy(pixels.transpose(2, 0, 1)[None].copy()).to(self.device)
        with torch.inference_mode():
            hidden = self.model(pixel_values=tensor).last_hidden_state[0, 1:1 + gh * gw]  # drop CLS
        feats = hidden.float().cpu().numpy().reshape(gh, gw, -1)
        return feats / np.maximum(np.linalg.norm(feats, axis=2, keepdims=True), 1e-8)

    def find(self, robot_image: np.ndarray, slot_mask: np.ndarray, object_mask: np.ndarray) -> list[SlotCandidate]:
        box = mask_box(slot_mask, 0.0, min_pad_px=0)
        if box is None:
            return []
        h, w = robot_image.shape[:2]
        feats = self.features(robot_image)
        gh, gw, _ = feats.shape
        weights = cv2.resize(slot_mask.astype(np.float32), (gw, gh), interpolation=cv2.INTER_AREA)
        if weights.sum() <= 0:
            return []
        slot_vector = (feats * weights[..., None]).sum((0, 1))
        slot_vector /= max(float(np.linalg.norm(slot_vector)), 1e-8)
        x0, y0, x1, y1 = box
        cell_w, cell_h = w / gw, h / gh
        win_h = int(np.clip(round((y1 - y0) / cell_h), 1, gh))
        win_w = int(np.clip(round((x1 - x0) / cell_w), 1, gw))
        means = window_means(feats, win_h, win_w)
        similarity = (means @ slot_vector) / np.maximum(np.linalg.norm(means, axis=2), 1e-8)
        side_cells = min(win_h, win_w)
        coarse = nms_peaks(similarity.astype(np.float32), float(self.cfg.dinov2_threshold), float(self.cfg.nms) * side_cells,
                           int(self.cfg.max_slots) + 8)
        # a window's cell position is coarse (one patch); the slot's own template places it to the pixel
        from slotnet.imageio import to_gray

        gray = to_gray(robot_image)
        template = gray[y0:y1, x0:x1]
        reach = int(np.ceil(max(cell_w, cell_h)))
        peaks = []
        for j, i, score in coarse:
            box_x = int(round(j * cell_w + (win_w * cell_w - (x1 - x0)) / 2))
            box_y = int(round(i * cell_h + (win_h * cell_h - (y1 - y0)) / 2))
            px, py = refine_ncc(gray, template, box_x, box_y, reach)
            peaks.append((px, py, score))
        side = min(x1 - x0, y1 - y0)
        return candidates_from_peaks(peaks, (x0, y0), slot_mask, object_mask, float(self.cfg.max_object_overlap),
                                     float(self.cfg.nms) * side, int(self.cfg.max_slots))


BACKEND = Dinov2Slots
