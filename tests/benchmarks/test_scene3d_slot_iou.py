"""benchmarks.scene3d_slot_iou: slot IoU per setting on hand-made scene folders, against hand-computed values."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from benchmarks.scene3d_slot_iou import main, measure
from slotnet.errors import UserError

SIDE = 32


def _mask(rows: slice, cols: slice) -> np.ndarray:
    mask = np.zeros((SIDE, SIDE), dtype=np.uint8)
    mask[rows, cols] = 255
    return mask


def _scene(folder: Path, setting: str, changed: np.ndarray, slot: np.ndarray, end_object: np.ndarray) -> None:
    """A flat gray start, an end that is brighter (by 150 levels) exactly on ``changed``, and gt masks."""
    (folder / "gt").mkdir(parents=True)
    start = np.full((SIDE, SIDE, 3), 50, dtype=np.uint8)
    end = start.copy()
    end[changed > 0] = 200
    cv2.imwrite(str(folder / "human_start.jpg"), start, [cv2.IMWRITE_JPEG_QUALITY, 95])
    cv2.imwrite(str(folder / "human_end.jpg"), end, [cv2.IMWRITE_JPEG_QUALITY, 95])
    cv2.imwrite(str(folder / "gt" / "human_slot.png"), slot)
    cv2.imwrite(str(folder / "gt" / "human_end_object.png"), end_object)
    gt = {"setting": setting, "human_masks": {"slot_mask": "gt/human_slot.png", "object_mask": "gt/human_slot.png",
                                              "end_object_mask": "gt/human_end_object.png"}}
    (folder / "gt.json").write_text(json.dumps(gt))


@pytest.fixture()
def scenes(tmp_path: Path) -> Path:
    root = tmp_path / "bench"
    slot = _mask(slice(0, 8), slice(8, 16))
    # view: the difference is the 8 x 8 block left of the slot's right half: 32 / 96; the end object
    # covers the slot and the block before it: 64 / 96
    _scene(root / "view_0", "view", _mask(slice(0, 8), slice(4, 12)), slot, _mask(slice(0, 8), slice(4, 16)))
    # occupancy: the difference is the slot exactly (1.0); an empty end object scores 0
    _scene(root / "occupancy_0", "occupancy", slot, slot, np.zeros((SIDE, SIDE), dtype=np.uint8))
    return root


def test_per_setting_iou_matches_hand_computed(scenes: Path) -> None:
    text, payload = measure([str(scenes)], checkpoints=[])
    assert payload["counts"] == {"occupancy": 1, "view": 1}
    iou = payload["iou"]
    assert iou["image-diff"]["view"] == pytest.approx(100 * 32 / 96)
    assert iou["image-diff"]["occupancy"] == pytest.approx(100.0)
    assert iou["image-diff"]["all"] == pytest.approx((100 * 32 / 96 + 100.0) / 2)
    assert iou["object-mask"]["view"] == pytest.approx(100 * 64 / 96)
    assert iou["object-mask"]["occupancy"] == pytest.approx(0.0)
    assert "| image-diff | 100.0 | 33.3 | 66.7 |" in text


def test_a_scene_without_the_slot_mask_is_one_line_exit_2(scenes: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gt_path = scenes / "view_0" / "gt.json"
    gt_path.write_text(json.dumps({"setting": "view", "human_masks": {}}))
    assert main(["--scenes", str(scenes)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(gt_path) in err and "human_masks.slot_mask" in err
    with pytest.raises(UserError, match="no scene folder"):
        measure([str(scenes / "view_0" / "gt")], checkpoints=[])


def test_crop_both_scores_each_checkpoint_on_the_frame_and_on_the_change_crop(scenes: Path, tmp_path: Path) -> None:
    from slotnet.framing import FramedSlotNet
    from slotnet.model import SlotNet, SlotNetConfig

    checkpoint = tmp_path / "run" / "final"
    model = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8))
    model.save_pretrained(checkpoint)
    _, payload = measure([str(scenes)], checkpoints=[str(checkpoint)], crops=("none", "change"))
    rows = payload["iou"]
    assert {"slotnet:final", "slotnet:run/final crop=change"} <= set(rows)
    # the crop row is what the framed model itself predicts on the scenes, scored by hand
    start = cv2.cvtColor(cv2.imread(str(scenes / "occupancy_0" / "human_start.jpg")), cv2.COLOR_BGR2RGB)
    end = cv2.cvtColor(cv2.imread(str(scenes / "occupancy_0" / "human_end.jpg")), cv2.COLOR_BGR2RGB)
    mask = FramedSlotNet(SlotNet.from_pretrained(checkpoint), "change").predict(start, end).mask
    slot = _mask(slice(0, 8), slice(8, 16)) > 0
    assert rows["slotnet:run/final crop=change"]["occupancy"] == pytest.approx(100 * (mask & slot).sum() / (mask | slot).sum())


def test_select_both_adds_the_arrival_row_for_each_crop(scenes: Path, tmp_path: Path) -> None:
    from slotnet.arrival import ArrivalSelect
    from slotnet.framing import FramedSlotNet
    from slotnet.model import SlotNet, SlotNetConfig

    checkpoint = tmp_path / "run" / "final"
    SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8)).save_pretrained(checkpoint)
    _, payload = measure([str(scenes)], checkpoints=[str(checkpoint)], crops=("change",), selects=("all", "arrival"))
    rows = payload["iou"]
    assert set(rows) >= {"slotnet:run/final crop=change", "slotnet:run/final crop=change select=arrival"}
    start = cv2.cvtColor(cv2.imread(str(scenes / "occupancy_0" / "human_start.jpg")), cv2.COLOR_BGR2RGB)
    end = cv2.cvtColor(cv2.imread(str(scenes / "occupancy_0" / "human_end.jpg")), cv2.COLOR_BGR2RGB)
    mask = ArrivalSelect(FramedSlotNet(SlotNet.from_pretrained(checkpoint), "change")).predict(start, end).mask
    slot = _mask(slice(0, 8), slice(8, 16)) > 0
    union = (mask | slot).sum()
    expected = 100 * (mask & slot).sum() / union if union else 0.0
    assert rows["slotnet:run/final crop=change select=arrival"]["occupancy"] == pytest.approx(expected)
