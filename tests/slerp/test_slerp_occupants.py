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


def test_pieces_of_a_seat_board_are_no_occupants_and_a_box_standing_on_a_seat_is() -> None:
    """A seat tray's board (top 6 mm above the table) with seats 2-4 mm above it: where its depth is noisy the seats'
    tops come out as regions of their own, 12-13 mm above the table. They are part of the tray, not boxes standing in
    its slots; a 3 cm box on a seat is one."""
    from types import SimpleNamespace

    from slerp.reid.occupants import occupants
    from slerp.tabletop import Region

    h, w = 60, 90
    outline = np.zeros((h, w), bool)
    outline[5:55, 5:85] = True

    def region(col: int, height_m: float) -> Region:
        mask = np.zeros((h, w), bool)
        mask[20:30, col:col + 10] = True
        return Region(mask, height_m, 0.0004)

    seat_piece, another_piece, box = region(10, 0.0125), region(30, 0.013), region(60, 0.036)
    table = SimpleNamespace(objects=[seat_piece, another_piece, box], outline=outline, top_m=0.006)
    found = occupants(table, np.zeros((h, w), bool))  # type: ignore[arg-type]
    assert len(found) == 1 and found[0] is box


def test_a_tall_box_standing_in_a_slot_is_no_object_candidate_though_it_shows_outside_the_tray() -> None:
    """Other slots occupied: a tall box standing in the tray's far cavity, seen from the near side, shows mostly
    above the tray's outline in the image (under a third of it inside). Its base stands inside the tray, so it is an
    occupant, not a candidate for the object, though it looks like the object (the same size and colour)."""
    from slerp import default_config
    from slerp.registration import make_view
    from slerp.reid.geometric import GeometricReid, object_candidates
    from slerp.tabletop import build_tabletop, tray_outline

    tray_pose = synth.planar_pose(0.0, 0.0, 0.0)
    tray, cavities = synth.tray_boxes(tray_pose)
    size = (np.array([-0.015, -0.012, 0.0]), np.array([0.015, 0.012, 0.11]))
    occupant = synth.Box(*size, (200, 60, 60), synth.in_cavity_pose(tray_pose, cavities[4]), 3)
    pick = synth.Box(*size, (200, 60, 60), synth.planar_pose(0.32, 0.05, 20.0), 1)
    robot_camera = synth.camera_pose(np.array([0.16, -0.30, 0.26]), np.array([0.16, 0.08, 0.0]))
    depth, labels, rgb = synth.ray_cast([*tray, occupant, pick], robot_camera, K)
    robot_table = build_tabletop(depth.astype(np.float32), K, 0)
    assert robot_table is not None
    shown = labels == 3
    assert (shown & tray_outline(robot_table)).sum() < 0.4 * shown.sum()
    candidates = object_candidates(robot_table)
    assert len(candidates) == 1 and (candidates[0].mask & (labels == 1)).sum() > 0.9 * candidates[0].mask.sum()

    human_camera = synth.camera_pose(np.array([0.10, -0.28, 0.40]), np.array([0.14, 0.06, 0.0]))
    human_pick = synth.Box(*size, (200, 60, 60), synth.planar_pose(0.30, -0.02, -30.0), 1)
    h_depth, h_labels, h_rgb = synth.ray_cast([*tray, human_pick], human_camera, K)
    human_table = build_tabletop(h_depth.astype(np.float32), K, 1)
    assert human_table is not None
    reid = GeometricReid(default_config())
    mask, _, _ = reid.find_object(make_view(h_rgb, human_table), h_labels == 1, make_view(rgb, robot_table))
    assert (mask & (labels == 1)).sum() > 0.8 * (labels == 1).sum() and not (mask & shown).any()


def test_only_a_turn_that_lines_up_every_box_of_both_views_gains_the_bonus() -> None:
    """Other slots occupied: the robot tray holds boxes the human one did not. A turn that carries the one human box onto
    one of two robot boxes is no evidence (the previous bonus gave it the whole weight, and wrong turns won so in the
    occupancy setting); with the occupancy unchanged, the turn lining up both boxes gains the whole weight, one box
    alone a half."""
    from slerp.registration import TurnScore
    from slerp.reid.occupants import OCCUPANT_WEIGHT, with_occupants

    check = two_box_check()
    assert check.correspondence(np.eye(4)) == 2 and check.bonus(np.eye(4)) == OCCUPANT_WEIGHT
    swap = make_transform(np.diag([-1.0, -1.0, 1.0]), np.array([0.1, 0.0, 0.0]))
    assert check.bonus(swap) == 0.0  # each box on the other, of another height
    check.centres, check.sizes = check.centres[:1], check.sizes[:1]  # the human tray held the tall box only
    assert check.agreement(np.eye(4)) == 1.0  # it lands on the robot's tall box ...
    assert check.correspondence(np.eye(4)) == 0 and check.bonus(np.eye(4)) == 0.0  # ... but the low one is left over
    (bonus, _), = with_occupants([TurnScore(2.0, np.eye(4), "frames turn 0", {})], check)[0]
    assert bonus == 0.0
    check.target_labels = np.where(check.target_labels == 1, 1, 0).astype(np.int32)  # the robot tray: the tall box alone
    check.target, check.target_sizes = check.target_labels > 0, check.target_sizes[:1]
    assert check.correspondence(np.eye(4)) == 1 and check.bonus(np.eye(4)) == 0.5 * OCCUPANT_WEIGHT


def test_a_turn_lining_up_the_boxes_that_stayed_gains_the_bonus_when_it_alone_does() -> None:
    """Other slots occupied: a third human box moved away and a third robot box came. The turn that lines up the two
    boxes that stayed (more than any other turn) gains the whole weight; where another turn lines up as many, neither
    does; and one box lined up is no evidence."""
    from slerp.registration import TurnScore
    from slerp.reid.occupants import OCCUPANT_WEIGHT, with_occupants

    check = two_box_check()
    check.centres = np.vstack([check.centres, [[-0.1, 0.0, 0.5]]])  # a box 30 px left of the tall one, gone in the robot view
    check.sizes = np.vstack([check.sizes, [[0.05, 0.0016]]])
    check.target_labels[55:66, 20:31] = 3  # a new robot box, 60 px left of the tall one
    check.target, check.target_sizes = check.target_labels > 0, np.vstack([check.target_sizes, [[0.05, 0.0016]]])
    swap = make_transform(np.diag([-1.0, -1.0, 1.0]), np.array([0.1, 0.0, 0.0]))
    assert check.correspondence(np.eye(4)) == 0 and check.lined_up(np.eye(4)) == 2 and check.lined_up(swap) == 0
    turns = [TurnScore(2.0, swap, "frames turn 1", {}), TurnScore(1.8, np.eye(4), "frames turn 0", {})]
    scored, ranked = with_occupants(turns, check)
    assert [bonus for bonus, _ in scored] == [0.0, OCCUPANT_WEIGHT]
    assert ranked[0][2] == "frames turn 0"
    # another turn lining up two boxes as well: neither gains
    (first, _), (second, _) = with_occupants([turns[1], TurnScore(1.8, np.eye(4), "frames turn 2", {})], check)[0]
    assert first == second == 0.0
    # one box lined up (the low one moved too): no bonus
    check.centres, check.sizes = check.centres[[0, 2]], check.sizes[[0, 2]]
    assert check.lined_up(np.eye(4)) == 1
    assert [bonus for bonus, _ in with_occupants(turns, check)[0]] == [0.0, 0.0]
