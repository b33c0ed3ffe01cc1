"""Umeyama / RANSAC, lifting and the placement chain against hand-built cases."""
from __future__ import annotations

import numpy as np

from slerp.geometry import (
    Intrinsics,
    apply_transform,
    invert_transform,
    lift_pixels,
    make_transform,
    project_points,
    ransac_rigid,
    umeyama_rigid,
)
from slerp.place import chain_placement


def random_rigid(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return make_transform(rotation, rng.uniform(-0.3, 0.3, 3))


def test_umeyama_recovers_a_rigid_transform_exactly() -> None:
    rng = np.random.default_rng(0)
    truth = random_rigid(rng)
    source = rng.uniform(-0.05, 0.05, (20, 3)) + [0, 0, 0.5]
    fitted = umeyama_rigid(source, apply_transform(truth, source))
    np.testing.assert_allclose(fitted, truth, atol=1e-10)
    assert np.isclose(np.linalg.det(fitted[:3, :3]), 1.0)


def test_umeyama_never_returns_a_reflection() -> None:
    source = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    mirrored = source * [1, 1, -1]
    assert np.linalg.det(umeyama_rigid(source, mirrored)[:3, :3]) > 0


def test_ransac_ignores_outliers_and_uses_a_metric_threshold() -> None:
    rng = np.random.default_rng(1)
    truth = random_rigid(rng)
    source = rng.uniform(-0.05, 0.05, (60, 3)) + [0, 0, 0.5]
    target = apply_transform(truth, source)
    target[:20] += rng.uniform(0.02, 0.1, (20, 3))  # a third are gross outliers (2-10 cm)
    fit = ransac_rigid(source, target, threshold_m=0.004, min_inliers=6, iterations=300, seed=0)
    assert fit.transform is not None and fit.inliers == 40
    np.testing.assert_allclose(fit.transform, truth, atol=1e-9)


def test_too_few_inliers_is_a_failed_fit_with_a_reason_not_an_identity() -> None:
    rng = np.random.default_rng(2)
    source = rng.uniform(-0.05, 0.05, (10, 3))
    target = rng.uniform(-0.05, 0.05, (10, 3))  # no consistent motion at all
    fit = ransac_rigid(source, target, threshold_m=0.001, min_inliers=6, iterations=200, seed=0)
    assert fit.transform is None
    assert "inliers" in fit.reason and "6 needed" in fit.reason
    few = ransac_rigid(source[:2], target[:2], 0.01, 6, 10, 0)
    assert few.transform is None and "3-D matches" in few.reason


def test_lift_and_project_round_trip_and_no_depth_is_invalid() -> None:
    intr = Intrinsics(500.0, 520.0, 320.0, 240.0)
    depth = np.full((480, 640), 0.8, np.float32)
    depth[100, 200] = 0.0
    pixels = np.array([[10.0, 20.0], [600.0, 400.0], [200.0, 100.0], [700.0, 5.0]])
    points, valid = lift_pixels(pixels, depth, intr)
    assert valid.tolist() == [True, True, False, False]
    back, _ = project_points(points[valid], intr)
    np.testing.assert_allclose(back, pixels[valid], atol=1e-9)
    np.testing.assert_allclose(points[valid, 2], 0.8, atol=1e-6)


def test_chain_moves_the_robot_object_into_the_slot() -> None:
    """Build the three transforms from a world model and check T_i = T_S · T_O_H · T_O_RH."""
    rng = np.random.default_rng(3)
    world_to_robot, world_to_human = random_rigid(rng), random_rigid(rng)
    object_in_robot_scene, object_in_human_start = random_rigid(rng), random_rigid(rng)  # object -> world
    object_placed = random_rigid(rng)  # object -> world once in the demonstrated slot (human scene)
    slot_to_slot_i = random_rigid(rng)  # the robot scene's slot i relative to the human scene's slot (world)
    points_object = rng.uniform(-0.03, 0.03, (30, 3))  # object frame
    p_robot = apply_transform(world_to_robot @ object_in_robot_scene, points_object)
    # the three transforms as SLeRP estimates them from matches
    t_rh = world_to_human @ object_in_human_start @ invert_transform(object_in_robot_scene) @ invert_transform(world_to_robot)
    t_h = world_to_human @ object_placed @ invert_transform(object_in_human_start) @ invert_transform(world_to_human)
    t_s = world_to_robot @ slot_to_slot_i @ invert_transform(world_to_human)
    expected = apply_transform(world_to_robot @ slot_to_slot_i @ object_placed, points_object)
    np.testing.assert_allclose(apply_transform(chain_placement(t_s, t_h, t_rh), p_robot), expected, atol=1e-12)
