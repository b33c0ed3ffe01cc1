"""Seats lying on the table are registered as a layout of pads: 2-D rigid fits over pad-centre
correspondences on the table plane find the right pad though the layout moved and turned, a pad is hidden
and a stray pad of the same colour lies nearby."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from slerp.geometry import apply_transform
from slerp.seats import pad_layout_fits, planar_transform, plane_frame
from slerp.tabletop import Plane


def grid(rows: int, cols: int, pitch: float) -> np.ndarray:
    return np.array([[c * pitch, r * pitch] for r in range(rows) for c in range(cols)], np.float64)


def turn(points: np.ndarray, degrees: float, shift: tuple[float, float]) -> np.ndarray:
    a = np.deg2rad(degrees)
    rotation = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return points @ rotation.T + np.asarray(shift)


def best_pads(human: np.ndarray, robot: np.ndarray, slot: int) -> tuple[list[int], list[tuple]]:
    """The robot pad each best fit carries the human slot's centre onto, and the fits."""
    fits = pad_layout_fits(human, robot, 0.015)
    return [int(np.argmin(np.linalg.norm(robot - (rotation @ human[slot] + shift), axis=1))) for _, _, rotation, shift in fits], fits


def test_a_moved_and_turned_seat_layout_is_registered_onto_the_right_pad() -> None:
    rng = np.random.default_rng(0)
    layout = np.vstack([grid(2, 3, 0.07), [[0.21, 0.0]]])  # an L: no turn maps it onto itself
    human = layout + rng.normal(0, 0.002, layout.shape)  # a pad centre is a few mm off where a box stands on it
    moved = turn(layout, 70.0, (0.31, -0.12))
    slot = 4
    robot = np.vstack([np.delete(moved, 1, axis=0), [[0.1, 0.4]]])  # pad 1 hidden by the object, a stray pad
    expected = int(np.argmin(np.linalg.norm(robot - moved[slot], axis=1)))
    pads, fits = best_pads(human, robot, slot)
    assert len(fits) == 1 and fits[0][0] == 6 and pads == [expected]  # every visible pad matched, one fit
    matched, rms, rotation, shift = fits[0]
    assert np.linalg.norm(rotation @ human[slot] + shift - moved[slot]) < 0.004 and rms < 0.004


def test_a_symmetric_seat_layout_keeps_its_half_turn_as_a_second_fit() -> None:
    human = grid(2, 4, 0.07)
    moved = turn(human, -110.0, (-0.2, 0.15))
    robot = np.delete(moved, 6, axis=0)  # the slot's partner under the half turn is hidden: both fits match 7 pads
    pads, fits = best_pads(human, robot, 2)
    assert len(fits) == 2 and {f[0] for f in fits} == {7}
    assert int(np.argmin(np.linalg.norm(robot - moved[2], axis=1))) in pads  # the fixture scoring picks between them


def test_a_planar_fit_carries_points_between_two_table_planes() -> None:
    tilt = np.deg2rad(50.0)
    human = SimpleNamespace(plane=Plane(np.array([0.0, -np.sin(tilt), -np.cos(tilt)]), 0.6))
    robot = SimpleNamespace(plane=Plane(np.array([0.0, -np.cos(tilt), -np.sin(tilt)]), 0.5))
    a = np.deg2rad(30.0)
    rotation, shift = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]), np.array([0.05, -0.02])
    transform = planar_transform(human, robot, rotation, shift)
    points = apply_transform(plane_frame(human), np.array([[0.1, 0.2, 0.0], [0.3, -0.1, 0.004]]))  # (x, y, height)
    carried = apply_transform(np.linalg.inv(plane_frame(robot)), apply_transform(transform, points))
    expected = np.array([[*(rotation @ [0.1, 0.2] + shift), 0.0], [*(rotation @ [0.3, -0.1] + shift), 0.004]])
    np.testing.assert_allclose(carried, expected, atol=1e-9)
    np.testing.assert_allclose(robot.plane.height(apply_transform(transform, points)), [0.0, 0.004], atol=1e-9)
