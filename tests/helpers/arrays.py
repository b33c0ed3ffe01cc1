"""Small array helpers of several test modules."""
from __future__ import annotations

import numpy as np
import torch


def batch_tensor(image: np.ndarray) -> torch.Tensor:
    """uint8 (H, W, 3) -> a batch of one (1, 3, H, W)."""
    return torch.from_numpy(image).permute(2, 0, 1)[None].contiguous()


def box_mask(size: int, roi: list[int]) -> np.ndarray:
    """A bool (size, size) mask that is True inside ``roi`` = [x0, y0, x1, y1) (exclusive ends)."""
    out = np.zeros((size, size), bool)
    out[roi[1]:roi[3], roi[0]:roi[2]] = True
    return out


def iou_f1(pred: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    """IoU = |P&G| / |P|G| and F1 = 2|P&G| / (|P| + |G|) of two bool masks, both 1 when both are empty."""
    inter, n_pred, n_gt = int((pred & gt).sum()), int(pred.sum()), int(gt.sum())
    if n_pred + n_gt == 0:
        return 1.0, 1.0
    return inter / (n_pred + n_gt - inter), 2 * inter / (n_pred + n_gt)
