"""slerp.registration's fixture turns: a symmetric tray turned by its symmetry angle is told apart by a
label on it or by the static scene's turn prior, and reported as ambiguous when nothing tells the turns apart."""
from __future__ import annotations

import numpy as np
import pytest

from slerp.geometry import Intrinsics, invert_transform, make_transform, rotation_z
from slerp.registration import (
    AMBIGUOUS_MARGIN,
    View,
    fixture_turns,
    make_view,
    rotation_gap_deg,
    same_standpoint,
    turn_about_normal,
    turn_confidence,
    viewer_turn,
)
from slerp.tabletop import build_tabletop, tray_outline, tray_top_height
from tests.slerp.synthetic_tabletop import H, W, camera_pose, planar_pose, ray_cast, tray_boxes

K = Intrinsics(150.0 * W / 160, 150.0 * W / 160, W / 2, H / 2)
HUMAN_CAMERA = camera_pose(np.array([0.12, -0.25, 0.42]), np.array([0.1, 0.06, 0.0]))
ROBOT_CAMERA = camera_pose(np.array([0.30, -0.12, 0.45]), np.array([0.12, 0.06, 0.0]))
TRAY_CENTRE = make_transform(np.eye(3), np.array([-0.12, -0.08, 0.0]))  # the tray's boxes start at its corner


def tray_pose(x: float, y: float, yaw_deg: float) -> np.ndarray:
    """The tray centred at (x, y), turned by ``yaw_deg`` about its centre."""
    return planar_pose(x, y, yaw_deg) @ TRAY_CENTRE


def view(camera: np.ndarray, pose: np.ndarray, labelled: bool, name: str) -> View:
    boxes, _ = tray_boxes(pose)
    if not labelled:
        boxes = boxes[:-1]  # the dark mark near one corner is the tray's only asymmetric detail
    depth, _, rgb = ray_cast(boxes, camera, K)
    table = build_tabletop(depth.astype(np.float32), K, 0)
    assert table is not None and table.tray is not None
    return make_view(rgb, table, name)


def turns_of(labelled: bool, turn_deg: float, static_known: bool) -> tuple[list, np.ndarray]:
    """The ranked hypotheses for a tray turned by ``turn_deg`` between the views, and the true transform."""
    human_pose, robot_pose = tray_pose(0.1, 0.06, 10.0), tray_pose(0.12, 0.05, 10.0 + turn_deg)
    human = view(HUMAN_CAMERA, human_pose, labelled, "human_start")
    robot = view(ROBOT_CAMERA, robot_pose, labelled, "robot")
    camera_motion = invert_transform(ROBOT_CAMERA) @ HUMAN_CAMERA
    human.motions["robot"] = camera_motion if static_known else None  # the table's own cue, given here
    truth = invert_transform(ROBOT_CAMERA) @ robot_pose @ invert_transform(human_pose) @ HUMAN_CAMERA
    tops = (tray_top_height(human.tabletop), tray_top_height(robot.tabletop))
    return fixture_turns(human, tray_outline(human.tabletop), robot, tray_outline(robot.tabletop), tops), truth


def confidence(turns: list) -> tuple[float | None, list[int]]:
    return turn_confidence([(t.cues, t.transform) for t in turns])


def test_a_labelled_symmetric_tray_turned_by_a_half_turn_is_registered_the_right_way_round() -> None:
    turns, truth = turns_of(labelled=True, turn_deg=180.0, static_known=False)
    assert rotation_gap_deg(turns[0].transform, truth) < 5.0
    assert turns[0].parts["top_face"] > turns[1].parts["top_face"] + 0.2
    margin, close = confidence(turns)
    assert margin is not None and margin > AMBIGUOUS_MARGIN and close == []


def test_a_plain_symmetric_tray_turned_by_a_half_turn_is_reported_ambiguous() -> None:
    turns, _ = turns_of(labelled=False, turn_deg=180.0, static_known=False)
    margin, close = confidence(turns)
    assert margin is not None and abs(margin) < AMBIGUOUS_MARGIN
    assert len(close) == 1 and rotation_gap_deg(turns[close[0]].transform, turns[0].transform) > 170.0


def test_the_static_scene_prior_resolves_a_plain_tray_nudged_by_a_small_turn() -> None:
    turns, truth = turns_of(labelled=False, turn_deg=20.0, static_known=True)
    assert rotation_gap_deg(turns[0].transform, truth) < 5.0
    assert turns[0].parts["turn_deg"] == pytest.approx(20.0, abs=3.0)
    margin, close = confidence(turns)
    assert margin is not None and margin > AMBIGUOUS_MARGIN and close == []


def test_turn_about_the_table_normal_reads_the_yaw() -> None:
    normal = np.array([0.0, 0.0, 1.0])
    assert turn_about_normal(make_transform(rotation_z(np.deg2rad(-30.0)), np.zeros(3)), normal) == pytest.approx(-30.0)
    assert abs(turn_about_normal(make_transform(rotation_z(np.pi), np.zeros(3)), normal)) == pytest.approx(180.0)


def test_mirror_slot_counts_a_placement_in_the_symmetric_slot_only() -> None:
    from slerp.evaluate import mirror_slot

    masks = [np.zeros((20, 30), bool) for _ in range(3)]
    for k, mask in enumerate(masks):
        mask[5:15, 2 + 10 * k:8 + 10 * k] = True
    gt = {"robot_slot_masks": masks}
    assert mirror_slot(masks[2], gt, [2]) == 1.0  # the demonstrated slot's mirror
    assert mirror_slot(masks[1], gt, [2]) == 0.0  # another slot, not a symmetric one
    assert mirror_slot(masks[0], gt, [2]) == 0.0  # the right slot
    assert mirror_slot(None, gt, [2]) == 0.0


def test_two_cavities_joined_by_a_thin_bridge_are_split_and_one_cavity_is_kept() -> None:
    from slerp.tabletop import split_at_bridges

    joined = np.zeros((40, 60), bool)
    joined[5:35, 3:27] = joined[5:35, 33:57] = True
    joined[18:20, 27:33] = True  # the wall between them, lost in the depth
    parts = split_at_bridges(joined, 100)
    assert len(parts) == 2 and all(p.sum() >= 24 * 30 for p in parts)
    assert not (parts[0] & parts[1]).any() and np.array_equal(parts[0] | parts[1], joined)
    single = np.zeros((40, 60), bool)
    single[5:35, 3:57] = True
    assert len(split_at_bridges(single, 100)) == 1


def test_viewer_turn_is_zero_for_a_tray_kept_as_each_camera_sees_it_and_a_half_turn_otherwise() -> None:
    human = view(HUMAN_CAMERA, tray_pose(0.1, 0.06, 10.0), True, "human_start")
    robot = view(HUMAN_CAMERA, tray_pose(0.1, 0.06, 10.0), True, "robot")  # the same camera
    assert viewer_turn(np.eye(4), human, robot) == pytest.approx(0.0, abs=1.0)
    normal = human.tabletop.plane.normal
    flip = make_transform(2 * np.outer(normal, normal) - np.eye(3), np.zeros(3))  # a half turn about the table normal
    assert abs(viewer_turn(flip, human, robot)) == pytest.approx(180.0, abs=1.0)


def test_a_hypothesis_that_carries_the_tray_out_of_view_scores_last() -> None:
    """An extra hypothesis (a keypoint fit) may carry the whole fixture behind the camera: it is
    scored -1 on geometry and ranked last, not a KeyError."""
    human_pose, robot_pose = tray_pose(0.1, 0.06, 10.0), tray_pose(0.12, 0.05, 10.0)
    human = view(HUMAN_CAMERA, human_pose, True, "human_start")
    robot = view(ROBOT_CAMERA, robot_pose, True, "robot")
    tops = (tray_top_height(human.tabletop), tray_top_height(robot.tabletop))
    behind = make_transform(np.eye(3), np.array([0.0, 0.0, -5.0]))
    turns = fixture_turns(human, tray_outline(human.tabletop), robot, tray_outline(robot.tabletop), tops, extra=[behind])
    assert turns[-1].name == "keypoints" and turns[-1].parts["in_mask"] == -1.0 and turns[-1].parts["depth"] == 0.0
    assert turns[0].score > turns[-1].score


def test_the_viewer_tie_break_is_left_out_for_a_robot_camera_standing_elsewhere() -> None:
    """The viewer tie-break assumes both cameras look from where the person stood. A robot camera across the table,
    at another tilt, makes the true (barely moved) tray look half turned to it: there the turns are scored on the
    tray's own cues alone; from about the same place the tie-break stays."""
    human_pose, robot_pose = tray_pose(0.1, 0.06, 10.0), tray_pose(0.11, 0.06, 14.0)
    human = view(HUMAN_CAMERA, human_pose, False, "human_start")
    across = camera_pose(np.array([0.08, 0.36, 0.26]), np.array([0.1, 0.06, 0.0]))  # the table's other side, lower
    nearby = view(ROBOT_CAMERA, robot_pose, False, "robot")
    far = view(across, robot_pose, False, "robot_across")
    assert same_standpoint(human, nearby) and not same_standpoint(human, far)
    for robot, tie_break in ((nearby, True), (far, False)):
        human.motions[robot.name] = None  # no static scene: the viewer tie-break is the only prior
        tops = (tray_top_height(human.tabletop), tray_top_height(robot.tabletop))
        turns = fixture_turns(human, tray_outline(human.tabletop), robot, tray_outline(robot.tabletop), tops)
        assert len(turns) >= 2 and all("viewer_turn_deg" in t.parts for t in turns)
        kept_out = [t.score == pytest.approx(t.cues, abs=1e-9) for t in turns]
        assert not any(kept_out) if tie_break else all(kept_out)


def test_a_rendered_view_scene_s_cameras_are_read_as_standing_apart(tmp_path) -> None:  # noqa: ANN001 - pytest's tmp_path
    """A `view` benchmark scene (tuning seed 22000, scene 19): the robot camera, 145 degrees of azimuth away, looks at
    the same tilt as the human's (20 degrees) but from 35 % nearer. Each camera's tilt and distance read from its view's
    table plane match the renderer's, and the cameras are read as standing apart, so the viewer tie-break is left out
    (in such a scene, before the table texture stopped repeating, a plain symmetric tray went onto the mirror slot
    with it; without it the tray's own cues pick the turn)."""
    import json

    from slerp.benchmark import build_scene
    from slerp.registration import camera_pose_on_table
    from slerp.scene import load_scene
    from slotnet.seeding import derive_seed

    folder = tmp_path / "view_0019"
    build_scene(folder, "view", derive_seed(22000, "slerp-benchmark", "view", 19))
    scene = load_scene(folder, human_source="stills")
    cameras = json.loads((folder / "gt.json").read_text())["cameras"]
    views = {}
    for frame, camera in (("human_start", "human"), ("robot", "robot")):
        table = build_tabletop(scene.depths[frame], scene.camera(frame), 0)
        assert table is not None
        tilt, distance = camera_pose_on_table(table)
        assert tilt == pytest.approx(cameras[camera]["tilt_deg"], abs=1.0)
        assert distance == pytest.approx(cameras[camera]["distance_m"], abs=0.05)  # the renderer aims a little above the table
        views[frame] = make_view(scene.images[frame], table, frame)
    assert not same_standpoint(views["human_start"], views["robot"])
