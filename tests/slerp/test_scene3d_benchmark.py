"""`slerp benchmark` on 3-D scenes: the folder contract, exact ground truth, the video, determinism, resume."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from datagen.scene3d.layout import sample_scene
from datagen.scene3d.video import HumanVideo
from datagen.scene3d.views import OBJECT_ENTITY, camera_motion, robot_views
from slerp.benchmark import VARIATIONS, build_benchmark, build_scene
from slerp.cli import main
from slerp.geometry import Intrinsics, apply_transform, lift_mask
from slerp.scene import load_scene
from slotnet.imageio import read_mask

SEED = 11


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bench3d")
    assert main(["benchmark", "--out", str(out), "--setting", "view", "--n", "1", "--seed", str(SEED)]) == 0
    return out


def test_the_folder_follows_the_scene_contract(bench: Path) -> None:
    folder = bench / "view_0000"
    scene = load_scene(folder, with_gt=True)
    assert scene.gt is not None and scene.gt["setting"] == "view"
    gt = json.loads((folder / "gt.json").read_text())
    assert len(gt["transforms"]) == len(gt["robot_slot_masks"]) == len(gt["placed_object_masks"]) >= 1
    assert gt["robot_slots"][0] == gt["demonstrated_slot"]
    assert gt["object"]["kind"] in ("box", "cylinder") and len(gt["object"]["size_m"]) == 3
    assert gt["tray"]["slot_count"] >= 2 and set(gt["tray"]["pose_in_camera"]) == {"human", "robot"}
    assert np.asarray(gt["cameras"]["robot"]["camera_to_world"]).shape == (4, 4)
    extrinsics = json.loads((folder / "extrinsics.json").read_text())["camera_to_base"]
    assert extrinsics == gt["cameras"]["robot"]["camera_to_world"]
    for key in ("slot_mask", "object_mask", "end_object_mask"):
        assert read_mask(folder / gt["human_masks"][key]).sum() > 20, key
    for name in ("robot_end.jpg", "robot_end_depth.png"):
        assert (folder / name).is_file()
    depth = cv2.imread(str(folder / "robot_depth.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and (depth == 0).mean() < 0.2 and 300 < np.median(depth[depth > 0]) < 1500


def test_video_frames_depths_and_hand_free_ends(bench: Path) -> None:
    folder = bench / "view_0000"
    gt = json.loads((folder / "gt.json").read_text())
    video = gt["video"]
    capture = cv2.VideoCapture(str(folder / "human.mp4"))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    depths = sorted((folder / "human_depth").glob("*.png"))
    assert len(frames) == len(depths) == video["frames"] >= 30
    assert frames[0].shape == (480, 640, 3)
    first, last = video["hand_visible_frames"]
    assert video["start_frame"] < first <= last < video["end_frame"] < video["frames"]
    # the stills are the start and end frames: same render, before and after video compression
    start = cv2.imread(str(folder / "human_start.jpg")).astype(np.float64)
    same = np.abs(start - frames[video["start_frame"]]).mean()
    assert same < 10.0 and same < np.abs(start - frames[(first + last) // 2]).mean()
    np.testing.assert_array_equal(cv2.imread(str(depths[video["end_frame"]]), cv2.IMREAD_UNCHANGED),
                                  cv2.imread(str(folder / "human_end_depth.png"), cv2.IMREAD_UNCHANGED))


def test_hand_enters_from_a_frame_edge_and_first_and_last_frames_are_hand_free() -> None:
    spec = sample_scene(SEED, VARIATIONS["view"])
    video = HumanVideo(spec)
    shown = []
    for item in video.frames(with_points=()):
        hand = item.frame.mask("hand")
        shown.append(hand.sum())
        if item.index in (0, video.n_frames - 1):
            assert not item.hand_present and hand.sum() == 0
        if shown[-1] and sum(1 for s in shown if s) == 1:  # the first frame showing the hand
            border = np.concatenate([hand[0], hand[-1], hand[:, 0], hand[:, -1]])
            assert border.any(), "the hand appears away from the frame edges"
    assert max(shown) > 500
    object_start = video.renderer.frame(video.dynamic(0)[1]).mask(OBJECT_ENTITY)
    object_end = video.renderer.frame(video.dynamic(video.n_frames - 1)[1]).mask(OBJECT_ENTITY)
    assert object_start.sum() > 50 and object_end.sum() > 50 and (object_start & object_end).sum() < object_start.sum()


def test_gt_transform_moves_the_object_cloud_onto_the_placed_cloud() -> None:
    """Clean depth: T · (robot object points) lands on the object seen placed in robot_end within 1 mm."""
    spec = sample_scene(SEED, VARIATIONS["view"])
    robot = robot_views(spec)
    camera = spec.robot.camera
    intrinsics = Intrinsics(camera.fx, camera.fy, camera.cx, camera.cy)
    cloud = lift_mask(robot.start.mask(OBJECT_ENTITY), robot.start.depth, intrinsics)
    placed_mask = robot.end.mask(OBJECT_ENTITY)
    np.testing.assert_array_equal(placed_mask, robot.placed_masks[0])
    placed = lift_mask(placed_mask, robot.end.depth, intrinsics)
    transform = camera_motion(spec, robot.slots[0])
    moved = apply_transform(transform, cloud)
    # exact: every moved point lies on the surface of the placed solid
    placed_pose = camera.world_to_camera @ spec.placed_pose(spec.robot, robot.slots[0])
    local = apply_transform(np.linalg.inv(placed_pose), moved)
    half = spec.obj.half
    if spec.obj.kind == "box":
        gap = np.max(np.abs(local) - half, axis=1)
    else:
        gap = np.maximum(np.hypot(local[:, 0], local[:, 1]) - half[0], np.abs(local[:, 2]) - half[2])
    assert np.abs(gap).max() < 1e-6
    # against robot_end's depth, on the same rays: inverse depth is affine across a planar face, so its
    # bilinear interpolation at the moved point's sub-pixel position is the surface seen there
    u = moved[:, 0] / moved[:, 2] * camera.fx + camera.cx
    v = moved[:, 1] / moved[:, 2] * camera.fy + camera.cy
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    inside = (u0 >= 0) & (u0 < camera.width - 1) & (v0 >= 0) & (v0 < camera.height - 1)
    u, v, u0, v0, z = u[inside], v[inside], u0[inside], v0[inside], moved[inside, 2]
    corners = [(v0 + dv, u0 + du) for dv in (0, 1) for du in (0, 1)]
    seen = np.all([placed_mask[r, c] & (np.abs(robot.end.depth[r, c] - z) < 0.003) for r, c in corners], axis=0)
    assert seen.sum() > 0.3 * len(moved)  # the rest is hidden by the walls or turned away in the slot
    fu, fv = u - u0, v - v0
    weights = [(1 - fv) * (1 - fu), (1 - fv) * fu, fv * (1 - fu), fv * fu]
    end_depth = np.where(robot.end.depth > 0, robot.end.depth, np.inf)
    inverse = sum(w / end_depth[r, c] for w, (r, c) in zip(weights, corners, strict=True))
    error = np.abs(1.0 / inverse[seen] - z[seen])
    # exact inside a face; the few rays whose four neighbours straddle two faces stay within 1 mm
    assert np.quantile(error, 0.9) < 1e-6 and np.quantile(error, 0.99) < 1e-3
    assert len(placed) > 0.3 * len(cloud)
    np.testing.assert_allclose(transform[:3, :3] @ transform[:3, :3].T, np.eye(3), atol=1e-9)


def test_same_seed_gives_identical_bytes(bench: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    build_benchmark(again, "view", 1, SEED)
    first, second = bench / "view_0000", again / "view_0000"
    names = sorted(str(p.relative_to(first)) for p in first.rglob("*") if p.is_file())
    assert names == sorted(str(p.relative_to(second)) for p in second.rglob("*") if p.is_file())
    for name in names:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name


def test_rerun_keeps_complete_scenes_and_clears_leftovers(bench: Path, tmp_path: Path) -> None:
    folder = bench / "view_0000"
    stamp = (folder / "gt.json").stat().st_mtime_ns
    summaries = build_benchmark(bench, "view", 1, SEED)
    assert summaries[0]["resumed"] and (folder / "gt.json").stat().st_mtime_ns == stamp
    # a killed writer's temporary folder is removed when that scene is built again
    target = tmp_path / "scene"
    leftover = tmp_path / "scene.0123456789ab.tmp"
    leftover.mkdir()
    (leftover / "robot.jpg").write_bytes(b"partial")
    build_scene(target, "occupancy", seed=3)
    assert not leftover.exists() and (target / "gt.json").is_file()


def test_settings_change_what_they_say() -> None:
    view = sample_scene(5, VARIATIONS["view"])
    turn = abs((view.robot.camera_params["azimuth_deg"] - view.human.camera_params["azimuth_deg"] + 180) % 360 - 180)
    assert turn >= 39.9
    background = sample_scene(5, VARIATIONS["background"])
    assert background.robot.table is not background.human.table
    occupancy = [sample_scene(seed, VARIATIONS["occupancy"]) for seed in range(4)]
    assert all(s.robot.occupied != s.human.occupied for s in occupancy if s.tray.n_slots >= 3)
    for spec in (view, background, *occupancy):
        assert spec.demo_slot not in spec.human.occupied and spec.demo_slot not in spec.robot.occupied
        assert not np.allclose(spec.human.tray_pose, spec.robot.tray_pose)  # the tray moved between the views


def test_camera_shake_moves_whole_frames_only_while_the_hand_moves() -> None:
    from datagen.scene3d.video import STILL_PHASES, shifted

    spec = sample_scene(SEED, VARIATIONS["view"])
    video = HumanVideo(spec)
    shakes = [video.jitter(k) for k in range(video.n_frames)]
    phases = [video.state(k)[0] for k in range(video.n_frames)]
    assert all(s == (0, 0) for s, p in zip(shakes, phases, strict=True) if p in STILL_PHASES)
    assert any(s != (0, 0) for s in shakes)
    frame = video.renderer.frame(video.dynamic(0)[1])
    moved = shifted(frame, 1, -1)  # one pixel right and up
    np.testing.assert_array_equal(moved.depth[:-1, 1:], frame.depth[1:, :-1])
    np.testing.assert_array_equal(moved.prim[:-1, 1:], frame.prim[1:, :-1])
