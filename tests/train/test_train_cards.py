"""The model cards of a training run's folders: best/, final/ and checkpoint-N/model/."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from huggingface_hub import ModelCard

from slotnet.model_card import config_sha256


@pytest.mark.usefixtures("torch_one_thread")
def test_training_exports_carry_cards_with_the_data_hash_and_the_validation_iou(tmp_path: Path) -> None:
    from datagen.cli import main as datagen_main
    from train.cli import load_train_config
    from train.loop import run_training

    data = tmp_path / "data"
    assert datagen_main(["build", "--task", "egg in egg carton", "--out", str(data), "--no-progress", "canvas.size=96",
                         "num_sources=3", "per_slot=1", "splits.val=0.34", "splits.test=0.0"]) == 0
    run = tmp_path / "run"
    cfg = load_train_config(None, [f"data.train={data}", f"data.val={data}", f"output_dir={run}", "model.image_size=64",
                                   "train.batch_size=2",
                                   "data.num_workers=0", "data.shuffle_buffer=4", "data.shuffle_initial=2", "train.max_steps=2",
                                   "train.checkpointing_steps=2", "train.validation_steps=2", "train.log_with=none",
                                   "train.image_steps=0", "train.lr_warmup_steps=1"])
    run_training(cfg)
    manifest = json.loads((data / "manifest.json").read_text())
    scores = json.loads((run / "best" / "val_scores.json").read_text())
    for folder in (run / "best", run / "final", run / "checkpoint-2" / "model"):
        meta = ModelCard.load(folder / "README.md").data.to_dict()
        own = meta["slotnet"]
        assert own["base_model"] == "random init (preset tiny)" and own["step"] == 2, folder
        assert own["data"]["config_sha256"] == config_sha256(cfg.data.to_dict())
        assert own["datasets"] == [{"path": str(data), "config_hash": manifest["config_hash"], "tasks": ["egg in egg carton"],
                                    "triplets": manifest["triplets"]}]
        assert own["validation"]["iou"] == round(scores["iou"], 4) and own["validation"]["step"] == 2
