"""Every Slot-Net folder gets a model card that huggingface_hub.ModelCard reads."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from huggingface_hub import ModelCard

from slotnet.cli import main as slotnet_main
from slotnet.model import SlotNet, SlotNetConfig
from slotnet.model_card import INTENDED_USE, CardFacts, config_sha256

REPO = Path(__file__).resolve().parents[2]


def test_python_m_slotnet_init_writes_a_card(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "slotnet", "init", "--preset", "tiny", "--out", str(tmp_path / "C")],
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"},
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    card = ModelCard.load(tmp_path / "C" / "README.md")
    meta = card.data.to_dict()
    assert meta["license"] == "apache-2.0" and meta["library_name"] == "slotnet-factory"
    assert "base_model" not in meta  # random weights: no hub base model
    assert meta["slotnet"]["base_model"] == "random init (preset tiny)" and meta["slotnet"]["preset"] == "tiny"
    assert "validation" not in meta["slotnet"] and card.data.eval_results is None
    assert INTENDED_USE in card.text and "## Intended use" in card.text


def test_a_card_names_the_base_model_data_and_validation_iou(tmp_path: Path) -> None:
    model = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64))
    data = {"train": "runs/data", "train_split": "train"}
    model.card = CardFacts(base_model="facebook/sam-vit-base@main", data_config=data, step=40, val_iou=0.61234, val_f1=0.7,
                           val_step=30, datasets=({"path": "runs/data", "config_hash": "abc", "tasks": ["mug on coaster"]},))
    folder = model.save_pretrained(tmp_path / "m")
    card = ModelCard.load(folder / "README.md")
    meta = card.data.to_dict()
    assert meta["base_model"] == "facebook/sam-vit-base" and meta["slotnet"]["base_model"] == "facebook/sam-vit-base@main"
    assert meta["slotnet"]["data"] == {"config": data, "config_sha256": config_sha256(data)}
    assert meta["slotnet"]["datasets"][0]["config_hash"] == "abc"
    assert meta["slotnet"]["validation"] == {"iou": 0.6123, "f1": 0.7, "step": 30} and meta["slotnet"]["step"] == 40
    (result,) = card.data.eval_results
    assert result.metric_type == "iou" and result.metric_value == 0.6123
    assert "validation slot IoU 0.6123 at step 30" in card.text
    assert SlotNet.from_pretrained(folder).config.to_dict() == model.config.to_dict()  # the card changes no loading


def test_init_from_sam_names_the_weights(tmp_path: Path) -> None:
    import torch
    from transformers import SamModel

    torch.manual_seed(0)
    SamModel(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8).sam_config()).save_pretrained(tmp_path / "sam")
    assert slotnet_main(["init", "--from-sam", str(tmp_path / "sam"), "--out", str(tmp_path / "C")]) == 0
    meta = ModelCard.load(tmp_path / "C" / "README.md").data.to_dict()
    assert meta["slotnet"]["base_model"] == str(tmp_path / "sam") and "base_model" not in meta  # a path is no hub id
