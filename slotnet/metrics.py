"""Slot-segmentation metrics, shared by validation (train) and ``slotnet evaluate``.

Per image: IoU = |P∩G| / |P∪G|, precision = |P∩G| / |P|, recall = |P∩G| / |G|,
F1 = 2|P∩G| / (|P| + |G|). When prediction and ground truth are both empty every score is 1
(a perfect answer). When only one is empty, every score is 0 (a metric whose denominator is zero
counts as 0 rather than a vacuous 1).

The reported figure is the MEAN OVER IMAGES, in percent, as in the paper (not a pooled IoU).
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

METRIC_NAMES = ("iou", "f1", "precision", "recall")


def mask_scores(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """Scores in [0, 1] for one image. ``pred`` and ``gt`` are bool arrays of the same shape."""
    pred = np.asarray(pred, dtype=bool)
    gt = np.asarray(gt, dtype=bool)
    if pred.shape != gt.shape:
        raise ValueError(f"prediction {pred.shape} and ground truth {gt.shape} differ in shape")
    inter = float(np.count_nonzero(pred & gt))
    n_pred = float(np.count_nonzero(pred))
    n_gt = float(np.count_nonzero(gt))
    union = n_pred + n_gt - inter
    if n_pred == 0 and n_gt == 0:
        return {"iou": 1.0, "f1": 1.0, "precision": 1.0, "recall": 1.0}
    return {
        "iou": inter / union,
        "f1": 2.0 * inter / (n_pred + n_gt),
        "precision": inter / n_pred if n_pred else 0.0,
        "recall": inter / n_gt if n_gt else 0.0,
    }


def batch_mask_scores(pred: Any, gt: Any) -> dict[str, Any]:
    """Per-image scores for a batch of torch bool tensors (B, H, W); returns tensors of shape (B,)."""
    import torch

    pred = pred.bool().flatten(1)
    gt = gt.bool().flatten(1)
    inter = (pred & gt).sum(1).double()
    n_pred = pred.sum(1).double()
    n_gt = gt.sum(1).double()
    union = n_pred + n_gt - inter
    both_empty = (n_pred == 0) & (n_gt == 0)
    one = torch.ones_like(inter)
    iou = torch.where(both_empty, one, inter / union.clamp(min=1))
    f1 = torch.where(both_empty, one, 2 * inter / (n_pred + n_gt).clamp(min=1))
    precision = torch.where(both_empty, one, torch.where(n_pred > 0, inter / n_pred.clamp(min=1), 0 * one))
    recall = torch.where(both_empty, one, torch.where(n_gt > 0, inter / n_gt.clamp(min=1), 0 * one))
    return {"iou": iou, "f1": f1, "precision": precision, "recall": recall}


@dataclass
class MeanScores:
    """Accumulates per-image scores; ``summary()`` gives means in percent, overall and per task."""

    sums: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    count: int = 0
    per_task: dict[str, "MeanScores"] = field(default_factory=dict)

    def add(self, scores: dict[str, float], task: str | None = None) -> None:
        for name in METRIC_NAMES:
            self.sums[name] += float(scores[name])
        self.count += 1
        if task is not None:
            self.per_task.setdefault(task, MeanScores()).add(scores)

    def update(self, pred: np.ndarray, gt: np.ndarray, task: str | None = None) -> dict[str, float]:
        scores = mask_scores(pred, gt)
        self.add(scores, task)
        return scores

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"n": self.count}
        for name in METRIC_NAMES:
            out[name] = 100.0 * self.sums[name] / self.count if self.count else float("nan")
        return out

    def task_summaries(self) -> dict[str, dict[str, Any]]:
        return {task: m.summary() for task, m in sorted(self.per_task.items())}
