"""Slot-Net rows (tiny checkpoints) and the SAM object-box baseline (tiny random SAM) in `slotnet evaluate`."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from slotnet.baselines import mask_box, sam_box
from slotnet.cli import main as slotnet_main
from slotnet.evaluate import evaluate
from slotnet.framing import FramedSlotNet
from slotnet.refine import RefineSettings
from tests.helpers.arrays import iou_f1
from tests.helpers.eval_data import make_triplets, write_plain


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread() -> object:
    """Tiny models gain nothing from threads; one thread avoids OpenMP contention on a busy machine."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def tiny_checkpoints(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from slotnet.model import SlotNet, SlotNetConfig

    root = tmp_path_factory.mktemp("ckpts")
    out = {}
    for name, prompt in (("tiny_diff", "diff"), ("tiny_end", "end")):
        model = SlotNet(SlotNetConfig.from_preset("tiny", prompt=prompt, image_size=64))
        out[name] = model.save_pretrained(root / name)
    return out


def test_slotnet_rows_agree_with_model_predict(tmp_path: Path, tiny_checkpoints: dict[str, Path]) -> None:
    from slotnet.model import SlotNet

    triplets = make_triplets(5, seed=20)
    folder = write_plain(tmp_path / "frames", triplets, "png")
    result = evaluate([str(folder)], checkpoints=[str(p) for p in tiny_checkpoints.values()],
                      baselines="image-diff", batch_size=2, device="cpu", worst=2)
    methods = result["datasets"][str(folder)]["methods"]
    assert list(methods) == ["image-diff", "slotnet:tiny_diff", "slotnet:tiny_end"]
    assert result["methods"]["slotnet:tiny_diff"]["prompt"] == "diff"
    assert result["methods"]["slotnet:tiny_end"]["label"] == "slotnet:tiny_end (prompt=end)"
    assert result["worst"]["method"] == "slotnet:tiny_diff"  # the first Slot-Net gets the worst list
    unrefined = evaluate([str(folder)], checkpoints=[str(p) for p in tiny_checkpoints.values()], baselines="none",
                         batch_size=2, device="cpu", refine=RefineSettings.from_mapping({"mode": "none"}))
    assert unrefined["methods"]["slotnet:tiny_end"]["label"] == "slotnet:tiny_end (prompt=end, refine=none)"
    # Independent check: one model.predict per sample (refined on START by default: slotnet.refine) and hand-written
    # IoU/F1 means.
    for name, path in tiny_checkpoints.items():
        model = SlotNet.from_pretrained(path)
        for rows, predict in ((methods, FramedSlotNet(model, "none").predict),
                              (unrefined["datasets"][str(folder)]["methods"], model.predict)):
            scores = [iou_f1(predict(t["start"], t["end"]).mask, t["slot"]) for t in triplets]
            assert rows[f"slotnet:{name}"]["iou"] == pytest.approx(100 * np.mean([s[0] for s in scores]), abs=0.1)
            assert rows[f"slotnet:{name}"]["f1"] == pytest.approx(100 * np.mean([s[1] for s in scores]), abs=0.1)
    assert methods["slotnet:tiny_diff"]["iou"] != unrefined["datasets"][str(folder)]["methods"]["slotnet:tiny_diff"]["iou"]


def test_cli_slotnet_row_sheet_and_same_named_checkpoints(tmp_path: Path, tiny_checkpoints: dict[str, Path],
                                                          capsys: pytest.CaptureFixture) -> None:
    import shutil

    folder = write_plain(tmp_path / "frames", make_triplets(3, seed=21))
    for run in ("run_a", "run_b"):
        shutil.copytree(tiny_checkpoints["tiny_diff"], tmp_path / run / "final")
    out, sheet = tmp_path / "r.json", tmp_path / "worst.png"
    code = slotnet_main(["evaluate", "--data", str(folder), "--checkpoint", str(tmp_path / "run_a" / "final"),
                         "--checkpoint", str(tmp_path / "run_b" / "final"), "--baselines", "none",
                         "--json", str(out), "--sheet", str(sheet), "--worst", "2", "--device", "cpu", "--quiet"])
    assert code == 0
    result = json.loads(out.read_text())
    methods = result["datasets"][str(folder)]["methods"]
    assert list(methods) == ["slotnet:run_a/final", "slotnet:run_b/final"]
    # The same weights give the same scores.
    assert methods["slotnet:run_a/final"]["iou"] == methods["slotnet:run_b/final"]["iou"]
    assert "| slotnet:run_a/final (prompt=diff) |" in capsys.readouterr().out
    assert sheet.is_file() and len(result["worst"]["cases"]) == 2


def test_mask_box_and_sam_box_hand_computed() -> None:
    mask = np.zeros((50, 100), dtype=bool)
    mask[10:20, 30:61] = True
    assert mask_box(mask) == (30, 10, 60, 19)
    assert mask_box(np.zeros((4, 4), dtype=bool)) is None
    # 100x50 -> long side 64: 64x32, scale 0.64 on both axes.
    assert sam_box((30, 10, 60, 19), (50, 100), 64) == pytest.approx([19.2, 6.4, 38.4, 12.16])


def test_object_box_row_with_tiny_sam(tmp_path: Path) -> None:
    from transformers import SamModel

    from slotnet.model import SlotNetConfig

    sam_dir = tmp_path / "tiny_sam"
    SamModel(SlotNetConfig.from_preset("tiny", image_size=64).sam_config()).save_pretrained(sam_dir)
    triplets = make_triplets(4, seed=22)
    triplets[3]["obj"] = None  # one sample without objmask: not scored by the objmask baselines
    folder = write_plain(tmp_path / "frames", triplets, "png")
    out = tmp_path / "r.json"
    code = slotnet_main(["evaluate", "--data", str(folder), "--sam", str(sam_dir), "--json", str(out),
                         "--device", "cpu", "--batch-size", "3", "--quiet"])
    assert code == 0
    entry = json.loads(out.read_text())["datasets"][str(folder)]
    assert list(entry["methods"]) == ["image-diff", "object-mask", "object-box"]
    assert entry["methods"]["object-box"]["n"] == 3 and entry["methods"]["image-diff"]["n"] == 4
    assert "object-box: scored on 3 of 4 samples (1 have no objmask)" in entry["notes"]
    assert 0.0 <= entry["methods"]["object-box"]["iou"] <= 100.0


def test_object_box_matches_transformers_sam_processor(tmp_path: Path) -> None:
    """Our torchvision-free SAM pre/post-processing vs transformers' own (PIL) SAM image processor."""
    import torch
    from transformers import SamModel
    from transformers.models.sam.image_processing_pil_sam import SamImageProcessorPil

    from slotnet.baselines import ObjectBoxBaseline
    from slotnet.datasets import EvalSample
    from slotnet.model import SlotNetConfig

    SamModel(SlotNetConfig.from_preset("tiny", image_size=64).sam_config()).save_pretrained(tmp_path / "sam")
    baseline = ObjectBoxBaseline(tmp_path / "sam")
    processor = SamImageProcessorPil(size={"longest_edge": 64}, pad_size={"height": 64, "width": 64})
    rng = np.random.default_rng(23)
    for height, width in ((50, 90), (120, 80)):
        image = np.clip(rng.normal(120, 40, (height, width, 3)), 0, 255).astype(np.uint8)
        objmask = np.zeros((height, width), dtype=bool)
        objmask[height // 4:height // 2, width // 3:width // 2 + 5] = True
        x0, y0, x1, y1 = mask_box(objmask)
        inputs = processor(images=[image], return_tensors="pt")
        (rh, rw), (oh, ow) = inputs["reshaped_input_sizes"][0].tolist(), inputs["original_sizes"][0].tolist()
        boxes = torch.tensor([[[x0 * rw / ow, y0 * rh / oh, x1 * rw / ow, y1 * rh / oh]]])
        with torch.inference_mode():
            low_res = baseline.model(pixel_values=inputs["pixel_values"], input_boxes=boxes, multimask_output=False).pred_masks
        reference = processor.post_process_masks(low_res, inputs["original_sizes"], inputs["reshaped_input_sizes"])[0][0, 0].numpy()
        (ours,) = baseline.predict([EvalSample("k", "mem", objmask, objmask, {}, start=image)])
        assert ours.shape == (height, width) and 0.05 < reference.mean() < 0.95  # a non-trivial mask
        assert (ours & reference).sum() / (ours | reference).sum() > 0.98  # resize rounding only
