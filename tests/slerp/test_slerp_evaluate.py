"""`slerp evaluate` metrics against an independent numpy computation on a hand-made case."""
from __future__ import annotations

import itertools

import numpy as np

from slerp.evaluate import chamfer_distance, earth_movers_distance, linear_assignment, scene_metrics, summarise
from slerp.geometry import Intrinsics, make_transform


def hand_case() -> tuple[dict, np.ndarray, Intrinsics]:
    """A 40x60 robot view, depth 1 m everywhere, a 4x5 px object, placed 10 px to the right."""
    intr = Intrinsics(100.0, 100.0, 30.0, 20.0)
    depth = np.ones((40, 60), np.float32)
    obj = np.zeros((40, 60), bool)
    obj[10:14, 10:15] = True
    shift = make_transform(np.eye(3), np.array([0.1, 0.0, 0.0]))  # 0.1 m at 1 m depth = 10 px
    placed = np.zeros_like(obj)
    placed[10:14, 20:25] = True
    slot = np.zeros_like(obj)
    slot[8:16, 18:27] = True
    gt = {"robot_object_mask": obj, "robot_slot_masks": [slot], "transforms": [shift], "placed_object_masks": [placed]}
    return gt, depth, intr


def test_metrics_agree_with_independent_numpy() -> None:
    gt, depth, intr = hand_case()
    pred_obj = np.zeros_like(gt["robot_object_mask"])
    pred_obj[10:14, 11:16] = True  # one column off
    pred_slot = np.zeros_like(pred_obj)
    pred_slot[8:16, 20:27] = True
    pred_t = make_transform(np.eye(3), np.array([0.12, 0.0, 0.0]))  # 2 px too far
    m = scene_metrics(pred_obj, pred_slot, pred_t, gt, depth, intr)
    # IoU by hand: object 4x4 overlap of 4x5 + 4x5 - 16 = 24
    assert np.isclose(m["obj_iou"], 100 * 16 / 24)
    assert np.isclose(m["slot_iou"], 100 * (8 * 7) / (8 * 9))
    # precision: the object's 20 pixels land on columns 22..26; the placed mask holds 20..24 -> 3 of 5 columns
    assert np.isclose(m["precision"], 100 * 12 / 20)
    # Chamfer by hand: both clouds are the object's pixels at z = 1, 0.02 m apart along x
    rows, cols = np.nonzero(gt["robot_object_mask"])
    base = np.stack([(cols - 30) / 100.0, (rows - 20) / 100.0, np.ones(len(rows))], 1)
    pred, truth = base + [0.12, 0, 0], base + [0.1, 0, 0]
    d = np.sqrt(((pred[:, None] - truth[None]) ** 2).sum(-1))
    assert np.isclose(m["chamfer_m"], 0.5 * (d.min(1).mean() + d.min(0).mean()))
    # by hand: per direction, of the 5 columns 3 coincide, one is 1 px (0.01 m) and one 2 px away
    assert np.isclose(m["chamfer_m"], (0.01 + 0.02) / 5)
    # EMD: moving the cloud's mean by 0.02 m costs at least 0.02 per point, and the shift achieves it
    assert np.isclose(m["emd_m"], 0.02)


def test_missing_output_scores_as_empty_mask_and_identity() -> None:
    gt, depth, intr = hand_case()
    m = scene_metrics(None, None, None, gt, depth, intr)
    assert m["obj_iou"] == 0.0 and m["slot_iou"] == 0.0
    assert m["precision"] == 0.0  # the identity leaves the object where it is, off the placed mask
    # identity: columns 10..14 vs 20..24, nearest distances 10, 9, 8, 7, 6 px at 0.01 m per px
    assert np.isclose(m["chamfer_m"], 0.08)
    assert np.isclose(m["emd_m"], 0.1)
    summary = summarise([{"metrics": m}, {"metrics": {**m, "chamfer_m": 0.3}}])
    assert np.isclose(summary["chamfer_m"], (0.08 + 0.3) / 2) and summary["n"] == 2


def test_linear_assignment_is_optimal_against_brute_force() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 2, 5, 7):
        cost = rng.uniform(0, 1, (n, n))
        col = linear_assignment(cost)
        assert sorted(col.tolist()) == list(range(n))
        best = min(sum(cost[i, p[i]] for i in range(n)) for p in itertools.permutations(range(n)))
        assert np.isclose(cost[np.arange(n), col].sum(), best)


def test_emd_of_a_permuted_translated_cloud_is_the_translation() -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 1, (50, 3))
    b = a[rng.permutation(50)] + [0.001, 0, 0]
    assert np.isclose(earth_movers_distance(a, b), 0.001, atol=1e-9)
    assert np.isclose(chamfer_distance(a, a), 0.0)
