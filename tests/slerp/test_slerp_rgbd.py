"""The 3-D classical path on ray-cast tabletop scenes: tabletop analysis, geometric re-identification,
the depth demonstration, the human video, outputs a robot can use, and the evaluation's new metrics."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

import tests.slerp.synthetic_tabletop as synth
from slerp.cli import main
from slerp.geometry import make_transform, quaternion_to_rotation, rotation_to_quaternion, rotation_z
from slerp.place import DEFAULTS, Placer
from slerp.scene import load_scene
from slotnet.config import load_config
from slotnet.imageio import read_mask


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / float((a | b).sum())


@pytest.fixture(scope="module")
def clean_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("rgbd") / "clean"
    synth.write_scene(folder, slot_index=1, seed=0, video=True)
    return folder


@pytest.fixture(scope="module")
def noisy_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("rgbd") / "noisy"
    synth.write_scene(folder, slot_index=4, seed=3, video=True, noise=True)
    return folder


def test_tabletop_finds_the_table_the_tray_and_its_six_cavities(clean_scene: Path) -> None:
    from slerp.tabletop import build_tabletop, cavities

    scene = load_scene(clean_scene)
    table = build_tabletop(scene.depths["robot"], scene.camera("robot"), seed=0)
    assert table is not None
    # the table is z = 0 in the world: the camera's height above it is the plane offset
    assert table.plane.offset == pytest.approx(synth.camera_pose(np.array([0.35, -0.15, 0.45]), np.zeros(3))[2, 3], abs=0.003)
    assert table.tray is not None and table.tray.footprint_m2 == pytest.approx(0.24 * 0.16, rel=0.05)
    assert table.tray.height_m == pytest.approx(synth.TOP + 0.002, abs=0.003)
    assert len(cavities(table, 0.003, 40)) == 6


def test_plane_fit_prefers_the_table_to_a_larger_raised_top() -> None:
    """A raised plane with more points than the table, but with table points below it, is not the table."""
    from slerp.tabletop import fit_table_plane

    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.5, 0.5, (400, 2)), np.full(400, 1.0)]
    top = np.c_[rng.uniform(-0.3, 0.3, (700, 2)), np.full(700, 0.95)]  # 5 cm nearer the camera
    plane = fit_table_plane(np.vstack([table, top]), seed=0)
    assert plane is not None and plane.offset == pytest.approx(1.0, abs=1e-6)
    assert abs(plane.normal[2]) == pytest.approx(1.0, abs=1e-6)


def test_geometric_reid_finds_the_object_and_the_turned_tray_slot(noisy_scene: Path) -> None:
    scene = load_scene(noisy_scene, with_gt=True)
    shape = scene.shape("human_start")
    placer = Placer(load_config(DEFAULTS))
    assert placer.backends["reid"] == "geometric"
    entry = json.loads((noisy_scene / "gt.json").read_text())["human_masks"]
    given = {"human_slot_mask": read_mask(noisy_scene / entry["slot_mask"], shape),
             "human_object_mask": read_mask(noisy_scene / entry["object_mask"], shape),
             "human_end_object_mask": read_mask(noisy_scene / entry["end_object_mask"], shape)}
    placement = placer.place(scene, **given)
    assert scene.gt is not None
    assert iou(placement.robot_object_mask, scene.gt["robot_object_mask"]) > 0.75
    assert iou(placement.slots[0].mask, scene.gt["robot_slot_masks"][0]) > 0.75
    assert len(placement.slots) == 6  # the demonstrated slot and the five other empty cavities


def test_depth_demonstration_recovers_the_three_human_masks(noisy_scene: Path) -> None:
    scene = load_scene(noisy_scene)
    demo, _, _, _ = Placer(load_config(DEFAULTS)).demonstrate(scene)
    entry = json.loads((noisy_scene / "gt.json").read_text())["human_masks"]
    shape = scene.shape("human_start")
    assert demo.sources == {"slot_mask": "cavity", "object_mask": "depth", "end_object_mask": "depth"}
    assert iou(demo.slot_mask, read_mask(noisy_scene / entry["slot_mask"], shape)) > 0.75
    assert iou(demo.object_mask, read_mask(noisy_scene / entry["object_mask"], shape)) > 0.8
    assert iou(demo.end_object_mask, read_mask(noisy_scene / entry["end_object_mask"], shape)) > 0.7


def test_slotnet_slot_on_the_start_place_is_rejected() -> None:
    from slerp.demonstration import check_slotnet

    start = np.zeros((20, 20), bool)
    start[2:6, 2:6] = True
    end = np.zeros_like(start)
    end[12:16, 12:16] = True
    notes: list[str] = []
    assert not check_slotnet(start.copy(), end, start, end, notes)
    assert check_slotnet(end.copy(), end, start, end, notes)
    assert len(notes) == 2


def test_a_slotnet_slot_much_larger_than_the_end_object_is_rejected() -> None:
    """The measured failure: a slot 5x the end object, covering it, on a seat scene (human slot 94 -> 18)."""
    from slerp.demonstration import check_slotnet

    start = np.zeros((40, 40), bool)
    start[2:6, 2:6] = True
    end = np.zeros_like(start)
    end[20:24, 20:24] = True  # 16 px
    wide = np.zeros_like(start)
    wide[18:27, 18:27] = True  # 81 px around it: 0.20 of it on the end object
    half = end.copy()
    half[20:24, 22:24] = False  # inside the end object, covering only half of it
    notes: list[str] = []
    assert not check_slotnet(wide, end, start, end, notes)
    assert check_slotnet(end.copy(), end, start, end, notes)
    assert check_slotnet(half, end, start, end, notes, min_on_end=0.5)
    assert not check_slotnet(half, end, start, end, notes, min_on_end=0.6)
    assert "covers by 0.50" in notes[2]


@pytest.mark.parametrize(("kind", "slot_from_depth", "chosen"), [
    ("cavity", True, "cavity"), ("seat", True, "seat"), ("footprint", True, "footprint"), ("none", True, "slotnet"),
    ("none", False, "slotnet")])
def test_slotnet_stands_in_only_where_depth_found_no_slot(kind: str, slot_from_depth: bool, chosen: str) -> None:
    from types import SimpleNamespace

    from slerp.demonstration import choose_slot

    cfg = SimpleNamespace(demo=SimpleNamespace(slotnet_on_end=0.5, slot_from_depth=slot_from_depth))
    start = np.zeros((30, 30), bool)
    start[2:6, 2:6] = True
    end = np.zeros_like(start)
    end[12:18, 12:18] = True
    depth_slot = np.zeros_like(start)
    depth_slot[11:19, 11:19] = True
    slotnet_slot = end.copy()  # agrees with the video
    mask, source = choose_slot(depth_slot, kind, slotnet_slot, start, end, cfg, [])
    assert source == chosen
    assert np.array_equal(mask, slotnet_slot if chosen == "slotnet" else depth_slot)
    off = np.zeros_like(start)
    off[22:28, 22:28] = True  # disagrees: nowhere near the end object
    mask, source = choose_slot(depth_slot, kind, off, start, end, cfg, [])
    assert source == ("slotnet" if not slot_from_depth else kind)  # disagreeing: the depth slot, even when empty


def test_place_from_the_video_alone(clean_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    assert main(["place", "--scene", str(clean_scene), "--out", str(out), "--human-source", "video"]) == 0
    result = json.loads((out / "result.json").read_text())
    gt = json.loads((clean_scene / "gt.json").read_text())
    assert (result["video"]["start_frame"], result["video"]["end_frame"]) == (gt["video"]["start_frame"], gt["video"]["end_frame"])
    assert result["video"]["consistent"] and result["video"]["left_frame"] <= result["video"]["arrived_frame"]
    assert "start frame 0, end frame 9 of 12" in capsys.readouterr().out
    slot = result["slots"][0]
    transform = np.array(slot["transform"])
    scene = load_scene(clean_scene, with_gt=True)
    assert scene.gt is not None
    from slerp.evaluate import scene_metrics

    # the box is plain and symmetric: a half turn about its axis is as good, so the test is the Chamfer distance
    metrics = scene_metrics(None, None, transform, scene.gt, scene.depths["robot"], scene.camera("robot"))
    assert metrics["chamfer_m"] < 0.01
    assert slot["position"] == pytest.approx(transform[:3, 3].tolist(), abs=1e-5)
    np.testing.assert_allclose(quaternion_to_rotation(np.array(slot["quaternion_xyzw"])), transform[:3, :3], atol=1e-4)


def test_extrinsics_give_every_transform_in_the_base_frame(clean_scene: Path, tmp_path: Path) -> None:
    folder = tmp_path / "scene"
    shutil.copytree(clean_scene, folder)
    extrinsics = make_transform(rotation_z(0.7), np.array([0.4, -0.1, 0.6]))
    (folder / "extrinsics.json").write_text(json.dumps({"camera_to_base": extrinsics.tolist()}))
    out = tmp_path / "out"
    assert main(["place", "--scene", str(folder), "--out", str(out), "--human-source", "video"]) == 0
    slot = json.loads((out / "result.json").read_text())["slots"][0]
    camera = np.array(slot["transform"])
    base = np.array(slot["base"]["transform"])
    np.testing.assert_allclose(base, extrinsics @ camera @ np.linalg.inv(extrinsics), atol=1e-9)
    centroid_camera = np.array(slot["placed_centroid"])
    np.testing.assert_allclose(slot["base"]["placed_centroid"], extrinsics[:3, :3] @ centroid_camera + extrinsics[:3, 3], atol=1e-5)
    (folder / "extrinsics.json").write_text(json.dumps({"camera_to_base": np.eye(3).tolist()}))
    assert main(["place", "--scene", str(folder), "--out", str(out)]) == 2


def test_quaternion_round_trip() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        rotation = quaternion_to_rotation(q)
        back = rotation_to_quaternion(rotation)
        np.testing.assert_allclose(quaternion_to_rotation(back), rotation, atol=1e-9)
        assert back[3] >= 0


def test_no_transform_exits_3(clean_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    tiny = np.zeros((synth.H, synth.W), np.uint8)
    tiny[0:2, 0:2] = 255  # a 2x2 px robot "object": no frame, no keypoints
    cv2.imwrite(str(tmp_path / "tiny.png"), tiny)
    code = main(["place", "--scene", str(clean_scene), "--out", str(tmp_path / "o"), "--robot-object-mask", str(tmp_path / "tiny.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3 and len(err) == 1 and err[0].startswith("error: no slot got a transform")


@pytest.mark.parametrize("damage, expect", [
    ("drop_depth", "1 1 depth PNGs but video"),
    ("single_frame", "a single frame"),
    ("moving_end", "no still end"),
    ("unreadable", "cv2 cannot open it"),
])
def test_bad_video_is_one_line_exit_2(clean_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture, damage: str, expect: str) -> None:
    folder = tmp_path / "scene"
    shutil.copytree(clean_scene, folder)
    depth_files = sorted((folder / "human_depth").glob("*.png"))
    frames = [cv2.imread(str(folder / "human_start.jpg"))]
    if damage == "drop_depth":
        depth_files[-1].unlink()
        expect = "11 depth PNGs but video"
    elif damage in ("single_frame", "moving_end"):
        from slotnet.video import read_video_frames

        frames = [cv2.cvtColor(f, cv2.COLOR_RGB2BGR) for f in read_video_frames(folder / "human.mp4")]
        keep = 1 if damage == "single_frame" else len(frames) - 3  # cut the still end
        writer = cv2.VideoWriter(str(folder / "human.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10, (synth.W, synth.H))
        for frame in frames[:keep]:
            writer.write(frame)
        writer.release()
        for path in depth_files[keep:]:
            path.unlink()
    else:
        (folder / "human.mp4").write_bytes(b"not a video")
    code = main(["place", "--scene", str(folder), "--out", str(tmp_path / "o"), "--human-source", "video"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and expect in err[0], err


def test_video_flags_and_the_shared_reader(clean_scene: Path, tmp_path: Path) -> None:
    from slotnet.video import read_video_frames, read_video_pair

    frames = read_video_frames(clean_scene / "human.mp4")
    start, end = read_video_pair(clean_scene / "human.mp4", 2, -1)
    assert np.array_equal(start, frames[2]) and np.array_equal(end, frames[-1])
    assert len(frames) == 12
    out = tmp_path / "out"
    assert main(["place", "--scene", str(clean_scene), "--out", str(out), "--human-video", str(clean_scene / "human.mp4"),
                 "--human-depth", str(clean_scene / "human_depth")]) == 0
    assert json.loads((out / "result.json").read_text())["video"]["end_frame"] == 9


def test_evaluate_three_ways_and_paper_style_ground_truth(clean_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    root = tmp_path / "scenes"
    shutil.copytree(clean_scene, root / "a")
    metrics = tmp_path / "m.json"
    assert main(["evaluate", "--scenes", str(root), "--json", str(metrics), "--human-source", "video"]) == 0
    result = json.loads(metrics.read_text())
    overall = result["overall"]
    assert overall["slot_recall"] == 100.0 and overall["chamfer_m"] < 0.01 and overall["all_slots_chamfer_m"] < 0.01
    assert overall["human_slot_iou"] > 75 and overall["human_object_iou"] > 80
    assert main(["evaluate", "--scenes", str(root), "--json", str(metrics), "--stage", "demonstration", "--human-source", "video"]) == 0
    demo = json.loads(metrics.read_text())["overall"]
    assert demo["human_slot_iou"] == pytest.approx(overall["human_slot_iou"]) and "obj_iou" not in demo
    assert main(["evaluate", "--scenes", str(root), "--json", str(metrics), "--human-masks", "given", "--human-source", "stills"]) == 0
    given = json.loads(metrics.read_text())["overall"]
    assert given["human_slot_iou"] == 100.0 and given["obj_iou"] > 75
    # the paper's ground truth: no 4x4, the placed object lifted from robot_end (the robot view with it placed)
    paper = root / "a"
    gt = json.loads((paper / "gt.json").read_text())
    del gt["transforms"]
    gt["placed_object_masks"] = [gt.pop("robot_end_object_mask")]
    (paper / "gt.json").write_text(json.dumps(gt))
    assert main(["evaluate", "--scenes", str(root), "--json", str(metrics), "--human-source", "video"]) == 0
    paper_result = json.loads(metrics.read_text())["overall"]
    assert paper_result["chamfer_m"] < 0.015 and paper_result["slot_iou"] == pytest.approx(overall["slot_iou"])
    (paper / "robot_end_depth.png").unlink()
    assert main(["evaluate", "--scenes", str(root), "--json", str(metrics), "--human-source", "video"]) == 2
    assert "robot_end_depth.png" in capsys.readouterr().err


def test_occupied_cavities_are_not_similar_slots(tmp_path: Path) -> None:
    folder = tmp_path / "occupied"
    synth.write_scene(folder, slot_index=1, seed=0, occupied=(3, 5))
    scene = load_scene(folder, with_gt=True)
    placement = Placer(load_config(DEFAULTS)).place(scene)
    assert scene.gt is not None and len(scene.gt["robot_slot_masks"]) == 4
    assert len(placement.slots) == 4
    for predicted, truth in zip(placement.slots, scene.gt["robot_slot_masks"][:1], strict=False):
        assert iou(predicted.mask, truth) > 0.75
    for truth in scene.gt["robot_slot_masks"]:  # every empty slot found once
        assert max(iou(s.mask, truth) for s in placement.slots) > 0.6


def test_a_marked_flat_seat_is_the_slot(tmp_path: Path) -> None:
    folder = tmp_path / "seats"
    synth.write_scene(folder, slot_index=1, seed=0, seats=True)
    scene = load_scene(folder)
    from slerp.demonstration import seat_footprint

    demo, views, _, _ = Placer(load_config(DEFAULTS)).demonstrate(scene)
    entry = json.loads((folder / "gt.json").read_text())["human_masks"]
    truth = read_mask(folder / entry["slot_mask"], scene.shape("human_start"))
    assert demo.sources["slot_mask"] == "seat"
    footprint = seat_footprint(views["human_start"].tabletop, demo.end_object_mask)
    assert iou(demo.slot_mask, truth) > 0.6 > iou(footprint, truth)  # the marked region, not only the object's footprint
