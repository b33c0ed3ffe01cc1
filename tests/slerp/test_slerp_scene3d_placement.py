"""`slerp place` / `evaluate` on a `slerp benchmark` 3-D scene (a tuning seed): from the video alone,
and with the human masks given, the classical backends meet the issue's targets on this scene."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from slerp.cli import main

SEED = 1000  # a tuning seed (the reported figures use other seeds)


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bench3d_place")
    assert main(["benchmark", "--out", str(out), "--setting", "view", "--n", "1", "--seed", str(SEED)]) == 0
    return out


@pytest.mark.parametrize("mode", [["--human-source", "video"], ["--human-masks", "given", "--human-source", "stills"]])
def test_classical_placement_on_a_3d_scene(bench: Path, tmp_path: Path, mode: list[str]) -> None:
    metrics_path = tmp_path / "metrics.json"
    assert main(["evaluate", "--scenes", str(bench), "--json", str(metrics_path), *mode]) == 0
    result = json.loads(metrics_path.read_text())
    assert result["backends"]["reid"] == "geometric"
    overall = result["overall"]
    assert overall["obj_iou"] >= 85 and overall["slot_iou"] >= 80 and overall["chamfer_m"] <= 0.01
    assert overall["slot_recall"] == 100
    scene = result["scenes"][0]
    if mode[1] == "video":
        gt = json.loads((bench / "view_0000" / "gt.json").read_text())["video"]
        first_hand, last_hand = gt["hand_visible_frames"]
        assert scene["video"]["start_frame"] < first_hand  # hand-free
        assert last_hand < scene["video"]["end_frame"] <= gt["end_frame"]  # hand-free, the scene still from there on
        assert overall["human_slot_iou"] >= 80 and overall["human_object_iou"] >= 85
