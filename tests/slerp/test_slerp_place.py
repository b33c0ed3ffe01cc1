"""`slerp place` / `benchmark` / `evaluate` end to end on synthetic scenes, and bad-input handling."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from slerp.cli import main
from slerp.evaluate import scene_metrics
from slerp.scene import load_scene
from tests.slerp.planar_scene import build_scene  # planar scenes: these backends assume one homography


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("bench") / "view_0000"
    build_scene(folder, "view", seed=12)
    return folder


def given_flags(folder: Path) -> list[str]:
    return ["--human-slot-mask", str(folder / "gt/human_slot.png"), "--human-object-mask", str(folder / "gt/human_object.png"),
            "--human-end-object-mask", str(folder / "gt/human_end_object.png"), "reid.backend=classical"]


def test_place_with_given_human_masks_meets_the_target(scene_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["place", "--scene", str(scene_dir), "--out", str(out), *given_flags(scene_dir)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["robot_object_mask"] == "object.png" and result["slots"][0]["mask"] == "slot_0.png"
    assert set(result["human"]) >= {"slot_mask", "object_mask", "end_object_mask"}
    assert result["backends"] == {"reid": "classical", "slots": "ncc", "matching": "sift", "track": "classical", "depth": "sensor"}
    assert (out / "overlay.jpg").is_file()
    scene = load_scene(scene_dir, with_gt=True)
    pred_object = cv2.imread(str(out / "object.png"), cv2.IMREAD_GRAYSCALE) > 127
    pred_slot = cv2.imread(str(out / "slot_0.png"), cv2.IMREAD_GRAYSCALE) > 127
    transform = np.array(result["slots"][0]["transform"])
    m = scene_metrics(pred_object, pred_slot, transform, scene.gt, scene.depths["robot"], scene.camera("robot"))
    assert m["slot_iou"] >= 90 and m["obj_iou"] >= 90
    assert m["chamfer_m"] <= 0.005 and m["precision"] >= 80


def test_place_with_a_random_slotnet_runs_end_to_end(scene_dir: Path, tmp_path: Path) -> None:
    from slotnet.model import SlotNet, SlotNetConfig

    checkpoint = tmp_path / "tiny"
    SlotNet(SlotNetConfig.from_preset("tiny", image_size=64)).save_pretrained(checkpoint)
    out = tmp_path / "out"
    code = main(["place", "--scene", str(scene_dir), "--checkpoint", str(checkpoint), "--out", str(out), "reid.backend=classical",
                 "demo.slot_from_depth=false"])
    assert code in (0, 3)  # 3: no slot got a transform
    result = json.loads((out / "result.json").read_text())
    sources = result["human"]["sources"]
    assert sources["object_mask"] == sources["end_object_mask"] == "depth"
    assert sources["slot_mask"] == "slotnet"  # demo.slot_from_depth=false: Slot-Net's slot, unchecked
    assert result["models"]["slotnet"] == str(checkpoint)
    for slot in result["slots"]:  # poor masks: every slot has a transform or says why not
        assert (slot["transform"] is None) == bool(slot["reason"])
    assert (out / "overlay.jpg").is_file()


def test_too_few_inliers_gives_a_null_transform_and_a_reason(scene_dir: Path, tmp_path: Path) -> None:
    tiny = np.zeros(cv2.imread(str(scene_dir / "robot.jpg")).shape[:2], np.uint8)
    tiny[5:8, 5:8] = 255  # a 3x3 px "object" in a corner: no keypoints to fit a transform on
    cv2.imwrite(str(tmp_path / "tiny.png"), tiny)
    out = tmp_path / "out"
    assert main(["place", "--scene", str(scene_dir), "--out", str(out), *given_flags(scene_dir),
                 "--robot-object-mask", str(tmp_path / "tiny.png")]) == 3
    result = json.loads((out / "result.json").read_text())
    assert all(slot["transform"] is None for slot in result["slots"])
    assert "object robot->human" in result["slots"][0]["reason"]


def test_evaluate_scores_and_prints_the_table(scene_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    root = tmp_path / "scenes"
    shutil.copytree(scene_dir, root / scene_dir.name)
    (root / "broken").mkdir()
    (root / "broken" / "gt.json").write_text("{}")
    out_json = tmp_path / "metrics.json"
    assert main(["evaluate", "--scenes", str(root), "--json", str(out_json), "--human-masks", "given", "reid.backend=classical"]) == 0
    result = json.loads(out_json.read_text())
    assert result["skipped"]["count"] == 1 and "broken" in result["skipped"]["scenes"][0]["scene"]
    assert result["settings"]["view"]["n"] == 1
    assert result["settings"]["view"]["slot_iou"] >= 90 and result["overall"]["chamfer_m_median"] <= 0.005
    printed = capsys.readouterr().out
    assert "Obj" in printed and "EMD" in printed and "view (n=1)" in printed


# ---- bad input: one line naming the file and the field, exit 2 -------------------------------------
def broken_copy(scene_dir: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "scene"
    shutil.copytree(scene_dir, folder)
    return folder


def run_place(folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> tuple[int, str]:
    code = main(["place", "--scene", str(folder), "--out", str(tmp_path / "o"), *given_flags(folder)])
    err = capsys.readouterr().err.strip()
    return code, err


def test_missing_file_is_one_line_exit_2(scene_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = broken_copy(scene_dir, tmp_path)
    (folder / "robot_depth.png").unlink()
    code, err = run_place(folder, tmp_path, capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "robot_depth.png" in err and "does not exist" in err


def test_depth_size_mismatch_names_the_file(scene_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = broken_copy(scene_dir, tmp_path)
    cv2.imwrite(str(folder / "human_end_depth.png"), np.zeros((10, 20), np.uint16))
    code, err = run_place(folder, tmp_path, capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "human_end_depth.png" in err and "20x10" in err


def test_eight_bit_depth_is_refused(scene_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = broken_copy(scene_dir, tmp_path)
    cv2.imwrite(str(folder / "robot_depth.png"), np.zeros((480, 640), np.uint8))
    code, err = run_place(folder, tmp_path, capsys)
    assert code == 2 and "robot_depth.png" in err and "uint16" in err


@pytest.mark.parametrize("field, value, expect", [("fx", -5, "robot.fx must be > 0"), ("cy", "12", "robot.cy must be a finite number"),
                                                  ("cx", 1e6, "robot.cx")])
def test_bad_intrinsics_field(scene_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture, field: str, value, expect: str) -> None:
    folder = broken_copy(scene_dir, tmp_path)
    data = json.loads((folder / "intrinsics.json").read_text())
    data["robot"][field] = value
    (folder / "intrinsics.json").write_text(json.dumps(data))
    code, err = run_place(folder, tmp_path, capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "intrinsics.json" in err and expect in err


def test_missing_intrinsics_camera(scene_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = broken_copy(scene_dir, tmp_path)
    (folder / "intrinsics.json").write_text(json.dumps({"human": {"fx": 1, "fy": 1, "cx": 1, "cy": 1}}))
    code, err = run_place(folder, tmp_path, capsys)
    assert code == 2 and "intrinsics.json" in err and "field robot" in err


def test_mask_of_the_wrong_size(scene_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((5, 5), np.uint8))
    code = main(["place", "--scene", str(scene_dir), "--out", str(tmp_path / "o"), "--human-slot-mask", str(tmp_path / "small.png")])
    err = capsys.readouterr().err
    assert code == 2 and "small.png" in err and "5x5" in err


def test_no_checkpoint_and_no_slot_mask(scene_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    code = main(["place", "--scene", str(scene_dir), "--out", str(tmp_path / "o"), "demo.slot_from_depth=false"])
    assert code == 2 and "--checkpoint" in capsys.readouterr().err
