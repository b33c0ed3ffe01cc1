"""datagen.scene3d: the tray's symmetric slots, its asymmetric details and how it turns between the views."""
from __future__ import annotations

import numpy as np

from datagen.scene3d.camera import PinholeCamera, look_at
from datagen.scene3d.layout import NUDGE_LIMIT_DEG, tray_turn
from datagen.scene3d.materials import Material
from datagen.scene3d.raycast import cast
from datagen.scene3d.tray import Tray, TrayDetail, pose_xy_yaw

GREY = Material(np.array([0.5, 0.5, 0.5]), None, 0.001)
RED = Material(np.array([0.9, 0.1, 0.1]), None, 0.001)


def grid_tray(rows: int, cols: int, slot_half: tuple[float, float], details: tuple[TrayDetail, ...] = ()) -> Tray:
    pitch = 2 * np.asarray(slot_half) + 0.01
    xs = (np.arange(cols) - (cols - 1) / 2) * pitch[0]
    ys = (np.arange(rows) - (rows - 1) / 2) * pitch[1]
    centers = np.array([[x, y] for y in ys for x in xs])
    half = np.array([xs.max() + slot_half[0] + 0.01, ys.max() + slot_half[1] + 0.01])
    return Tray("cavity", "rect", centers, np.asarray(slot_half, float), half, 0.006, 0.026, 0.006, True, GREY, None, details)


def test_a_row_of_slots_pairs_each_end_with_the_other_and_the_middle_with_none() -> None:
    tray = grid_tray(1, 3, (0.02, 0.015))
    assert tray.symmetry_turns() == [np.pi]
    assert tray.symmetric_slots(0) == [2] and tray.symmetric_slots(2) == [0] and tray.symmetric_slots(1) == []


def test_a_square_grid_of_square_slots_has_quarter_turns() -> None:
    square = grid_tray(3, 3, (0.02, 0.02))
    assert sorted(square.symmetry_turns()) == sorted([np.pi, np.pi / 2, -np.pi / 2])
    assert square.symmetric_slots(0) == [2, 6, 8] and square.symmetric_slots(4) == []
    oblong = grid_tray(3, 3, (0.02, 0.015))  # oblong slots: only the half turn maps the layout onto itself
    assert oblong.symmetric_slots(0) == [8]


def test_a_handle_sticks_out_at_one_end_only() -> None:
    plain = grid_tray(1, 3, (0.02, 0.015))
    hx, hy = plain.half_size
    handle = TrayDetail("handle", (hx + 0.01, 0.0), (0.01, 0.5 * hy), 0.0, plain.top_z, GREY)
    sticker = TrayDetail("sticker", (-hx + 0.005, 0.0), (0.004, 0.5 * hy), plain.top_z, plain.top_z + 0.0004, RED)
    tray = grid_tray(1, 3, (0.02, 0.015), (handle, sticker))
    lo, hi = tray.extent()
    assert np.allclose(lo, -plain.half_size) and np.isclose(hi[0], hx + 0.02) and np.isclose(hi[1], hy)
    camera = PinholeCamera(300.0, 300.0, 80.0, 60.0, 160, 120, look_at(np.array([0.0, 0.0, 0.6]), np.zeros(3), 0.0))
    hits = cast(camera, tray.primitives(pose_xy_yaw(0, 0, 0, 0)))
    cols = np.nonzero((hits.prim >= 0).any(axis=0))[0]
    centre_px = 80.0
    assert cols.max() - centre_px > centre_px - cols.min() + 4  # the handle's end lies farther from the centre


def test_tray_turns_are_mostly_nudges_and_sometimes_any_angle() -> None:
    rng = np.random.default_rng(0)
    turns = np.degrees([tray_turn(rng) for _ in range(4000)])
    small = np.abs(turns) <= NUDGE_LIMIT_DEG
    assert 0.6 < small.mean() < 0.75  # 55 % nudges plus the share of the wider draws that land within 35 degrees
    assert 0.08 < (np.abs(turns) > 90).mean() < 0.12  # half of the 20 % drawn at any angle
    assert np.abs(turns).max() <= 180.0
