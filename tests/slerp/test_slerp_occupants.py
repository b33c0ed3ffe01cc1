"""The tray turn's occupant bonus and free-slot rule, and a seat's colour on a printed tray, on hand-built cases."""
from __future__ import annotations

import numpy as np

import tests.slerp.synthetic_tabletop as synth
from slerp.geometry import Intrinsics, make_transform
from slerp.reid.occupants import SYMMETRY_MARGIN, OccupantCheck, first_free
from slerp.seats import nearer_than_surface, seat_colour

K = Intrinsics(150.0, 150.0, synth.W / 2, synth.H / 2)


def two_box_check() -> OccupantCheck:
    """A tall box at x = 0 and a low one at x = 0.1 m (0.5 m ahead) in both views, the robot's where the identity
    projects the human's."""
    check = OccupantCheck.__new__(OccupantCheck)  # the per-scene parts, set by hand
    check.centres = np.array([[0.0, 0.0, 0.5], [0.1, 0.0, 0.5]])
    check.sizes = np.array([[0.08, 0.0016], [0.03, 0.0016]])  # heights (m), footprints (m²)
    check.intrinsics = K
    labels = np.zeros((synth.H, synth.W), np.int32)
    labels[55:66, 75:86] = 1  # the tall box, around the image centre
    labels[55:66, 105:116] = 2  # the low one, 30 px (0.1 m at 0.5 m) to its right
    check.target_labels, check.target = labels, labels > 0
    check.target_sizes = np.array([[0.08, 0.0016], [0.03, 0.0016]])
    return check


def test_a_turn_that_swaps_a_tall_and_a_low_box_is_no_agreement() -> None:
    check = two_box_check()
    assert check.agreement(np.eye(4)) == 1.0
    swap = make_transform(np.diag([-1.0, -1.0, 1.0]), np.array([0.1, 0.0, 0.0]))  # a half turn about x = 0.05
    assert check.agreement(swap) == 0.0  # each box lands on the other, of another height
    check.target_sizes = np.array([[0.08, 0.0016], [0.08, 0.0016]])  # both robot boxes tall
    assert check.agreement(swap) == 0.5  # the tall human box lands on a tall robot box, the low one does not
    check.sizes = None  # sizes unknown: any robot box will do
    assert check.agreement(swap) == 1.0


def test_a_filled_cavity_of_unknown_size_matches_any_box() -> None:
    check = two_box_check()
    check.sizes = np.array([[np.nan, np.nan], [0.03, 0.0016]])  # the first: a cavity with something in it
    check.target_sizes = np.array([[0.05, 0.003], [np.nan, np.nan]])
    assert check.agreement(np.eye(4)) == 1.0  # the filled cavity on a box, the low box on a filled cavity
    swap = make_transform(np.diag([-1.0, -1.0, 1.0]), np.array([0.1, 0.0, 0.0]))
    assert check.agreement(swap) == 0.5  # the low box lands on a box 5 cm tall: no match


def test_the_first_near_best_turn_with_a_free_slot_is_taken() -> None:
    turns = [(np.eye(4) * k, f"turn {k}") for k in (1, 2, 3)]
    ranked = [(2.5, turns[0][0], turns[0][1]), (2.5 - 0.8 * SYMMETRY_MARGIN, turns[1][0], turns[1][1]),
              (2.5 - 1.5 * SYMMETRY_MARGIN, turns[2][0], turns[2][1])]

    def free_for(names: set[str]):  # noqa: ANN202 - a test helper
        return lambda transform: (float(transform[0, 0]), f"turn {int(transform[0, 0])}" in names)

    assert first_free(ranked, free_for({"turn 2"}))[:1] == (1,)  # the best's slot holds a box: the next turn's is free
    assert first_free(ranked, free_for({"turn 3"}))[0] == 0  # free only past the margin: the best
    rank, score, _, name, result = first_free(ranked, free_for(set()))
    assert (rank, score, name, result) == (0, 2.5, "turn 1", 1.0)


def test_a_seat_on_a_tray_printed_in_three_stripes_keeps_its_colour() -> None:
    """The stripes' per-channel median is the seat's own colour: the seat still differs from every pixel around it."""
    h, w = 90, 90
    stripes = np.array([[60.0, 200.0, 120.0], [200.0, 50.0, 180.0], [20.0, 130.0, 60.0]], np.float32)
    lab = stripes[(np.arange(w)[None, :] // 6 + np.arange(h)[:, None] // 6) % 3][..., :] * np.ones((h, w, 1), np.float32)
    seat_lab = np.array([60.0, 130.0, 120.0], np.float32)  # each channel the stripes' median
    seat = np.zeros((h, w), bool)
    seat[30:60, 30:60] = True
    lab[seat] = seat_lab
    top = np.ones((h, w), bool)
    colour = seat_colour(lab, top, seat, 12.0)
    assert colour is not None and np.allclose(colour, seat_lab)
    near = nearer_than_surface(lab, top, seat_lab, 30.0)
    assert (near == seat).all()  # the seat, and none of the stripes, though the surface's median is the seat's colour
