"""slotnet.metrics on hand-computed cases (per image, batched torch, and the mean over images)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from slotnet.metrics import MeanScores, batch_mask_scores, mask_scores


def _mask(shape: tuple[int, int], pixels: list[tuple[int, int]]) -> np.ndarray:
    mask = np.zeros(shape, dtype=bool)
    for row, col in pixels:
        mask[row, col] = True
    return mask


# pred has 3 pixels, gt 2, they share 1: IoU 1/4, F1 2*1/(3+2) = 2/5, precision 1/3, recall 1/2.
PRED = _mask((3, 4), [(0, 0), (0, 1), (1, 1)])
GT = _mask((3, 4), [(1, 1), (2, 3)])


def test_partial_overlap_hand_computed() -> None:
    scores = mask_scores(PRED, GT)
    assert scores == pytest.approx({"iou": 0.25, "f1": 0.4, "precision": 1 / 3, "recall": 0.5}, abs=1e-12)


def test_both_empty_scores_one() -> None:
    empty = np.zeros((5, 7), dtype=bool)
    assert mask_scores(empty, empty) == {"iou": 1.0, "f1": 1.0, "precision": 1.0, "recall": 1.0}


def test_one_side_empty_scores_zero() -> None:
    empty = np.zeros((3, 4), dtype=bool)
    assert mask_scores(empty, GT) == {"iou": 0.0, "f1": 0.0, "precision": 0.0, "recall": 0.0}
    assert mask_scores(PRED, empty) == {"iou": 0.0, "f1": 0.0, "precision": 0.0, "recall": 0.0}


def test_identical_and_disjoint() -> None:
    assert mask_scores(GT, GT)["iou"] == 1.0
    disjoint = _mask((3, 4), [(0, 3)])
    assert mask_scores(disjoint, GT) == {"iou": 0.0, "f1": 0.0, "precision": 0.0, "recall": 0.0}


def test_uint8_input_is_treated_as_bool_and_shapes_must_match() -> None:
    assert mask_scores(PRED.astype(np.uint8) * 255, GT)["iou"] == 0.25
    with pytest.raises(ValueError, match="differ in shape"):
        mask_scores(PRED, GT.T)


def test_batch_scores_match_per_image_hand_values() -> None:
    empty = np.zeros((3, 4), dtype=bool)
    pred = torch.from_numpy(np.stack([PRED, empty, empty, GT]))
    gt = torch.from_numpy(np.stack([GT, empty, GT, GT]))
    scores = batch_mask_scores(pred, gt)
    assert scores["iou"].tolist() == pytest.approx([0.25, 1.0, 0.0, 1.0])
    assert scores["f1"].tolist() == pytest.approx([0.4, 1.0, 0.0, 1.0])
    assert scores["precision"].tolist() == pytest.approx([1 / 3, 1.0, 0.0, 1.0])
    assert scores["recall"].tolist() == pytest.approx([0.5, 1.0, 0.0, 1.0])


def test_mean_is_over_images_in_percent_not_pooled() -> None:
    # Image A: IoU 1/4 (a 3-px pred, 2-px gt). Image B: both empty -> 1. Mean over images: 62.5 %.
    # A pooled IoU would be 1/4 (the empty image adds nothing): the two definitions differ here.
    mean = MeanScores()
    mean.update(PRED, GT, task="egg")
    empty = np.zeros((2, 2), dtype=bool)
    mean.update(empty, empty, task="cup")
    summary = mean.summary()
    assert summary["n"] == 2
    assert summary["iou"] == pytest.approx(62.5)
    assert summary["f1"] == pytest.approx(70.0)
    assert summary["precision"] == pytest.approx(100 * (1 / 3 + 1) / 2)
    assert summary["recall"] == pytest.approx(75.0)
    tasks = mean.task_summaries()
    assert list(tasks) == ["cup", "egg"]
    assert tasks["egg"]["iou"] == pytest.approx(25.0) and tasks["egg"]["n"] == 1
    assert tasks["cup"]["f1"] == pytest.approx(100.0)


def test_empty_mean_is_nan() -> None:
    summary = MeanScores().summary()
    assert summary["n"] == 0 and math.isnan(summary["iou"])
