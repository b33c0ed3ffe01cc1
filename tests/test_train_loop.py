"""The training loop, in process: CLI run + resume (checkpoint names, continued steps), exact resume
after SIGTERM, exports, NaN error, empty validation split. Tiny model at 64 px on datagen shards."""
from __future__ import annotations

import json
import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from slotnet.errors import UserError
from slotnet.model import SlotNet
from train.cli import load_train_config, main as train_main
from train.loop import NonFiniteLossError, run_training
from train.testing import write_toy_dataset

REPO = Path(__file__).resolve().parents[1]
CPU_TINY = REPO / "configs" / "slotnet_cpu_tiny.yaml"
# Small and fast: 64 px model, batch 2, no worker processes unless a test asks for them.
FAST = ["model.image_size=64", "train.batch_size=2", "data.num_workers=0", "data.shuffle_buffer=8",
        "data.shuffle_initial=4", "data.val_max_samples=8", "train.log_steps=1", "train.image_steps=2",
        "train.lr_warmup_steps=1"]


def _reset_accelerate() -> None:
    from accelerate.state import AcceleratorState, GradientState

    AcceleratorState._reset_state(reset_partial_state=True)
    GradientState._reset_state()


@pytest.fixture(autouse=True)
def fresh_accelerate():
    _reset_accelerate()
    yield
    _reset_accelerate()


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Tiny triplet shards (train and val splits) written by `datagen build` (procedural backends)."""
    from datagen.cli import main as datagen_main

    out = tmp_path_factory.mktemp("data") / "slots"
    code = datagen_main(["build", "--task", "egg in egg carton", "--task", "cup on coaster", "--out", str(out),
                         "--no-progress", "canvas.size=96", "num_sources=3", "per_slot=1", "splits.val=0.34",
                         "splits.test=0.0"])
    assert code == 0 and (out / "manifest.json").is_file()
    return out


def _checkpoints(run: Path) -> set[str]:
    return {p.name for p in run.iterdir() if p.name.startswith("checkpoint-")}


def _tensors_equal(a: Path, b: Path) -> bool:
    left, right = load_file(a / "model.safetensors"), load_file(b / "model.safetensors")
    return left.keys() == right.keys() and all(torch.equal(left[k], right[k]) for k in left)


def test_cli_run_then_resume_continues_with_the_exact_checkpoint_set(data: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    common = ["--config", str(CPU_TINY), f"data.train={data}", f"data.val={data}", f"output_dir={run}",
              "train.checkpointing_steps=2", "train.checkpoints_total_limit=2", "train.validation_steps=2", *FAST]
    assert train_main(["slotnet", *common, "train.max_steps=4"]) == 0
    assert _checkpoints(run) == {"checkpoint-2", "checkpoint-4"}
    assert list((run / "logs").rglob("events.out.tfevents.*")), "no tensorboard events"
    assert sorted(p.name for p in (run / "images").iterdir()) == ["step-0000002.png", "step-0000004.png"]
    for folder in ("final", "best"):
        assert {"config.json", "model.safetensors"} <= {p.name for p in (run / folder).iterdir()}
    saved = (run / "config.yaml").read_text()
    assert "max_steps: 4" in saved and "image_size: 64" in saved
    state = json.loads((run / "checkpoint-4" / "train_state.json").read_text())
    assert state["step"] == 4 and state["data"][0]["batches"] == 4

    assert train_main(["slotnet", *common, "train.max_steps=7", "train.resume=latest"]) == 0
    # The limit keeps the newest two; the run continued at 5 (not from 0: no checkpoint-2 again).
    assert _checkpoints(run) == {"checkpoint-6", "checkpoint-7"}
    log_text = (run / "train.log").read_text()
    assert re.search(r"resumed from \S*checkpoint-4 at step 4", log_text)
    steps_logged = [int(m) for m in re.findall(r"step (\d+)/7 loss", log_text)]
    assert steps_logged == [5, 6, 7]
    assert json.loads((run / "checkpoint-7" / "train_state.json").read_text())["step"] == 7

    # The exported model loads without a "module." prefix and gives the checkpoint model's logits.
    final = SlotNet.from_pretrained(run / "final")
    weights = load_file(run / "final" / "model.safetensors")
    assert not any(k.startswith("module.") for k in weights)
    from_ckpt = SlotNet(final.config)
    from_ckpt.load_state_dict(load_file(run / "checkpoint-7" / "model.safetensors"), strict=False)
    rng = np.random.default_rng(0)
    start = rng.integers(0, 256, (1, 3, 80, 80), dtype=np.uint8)
    end = start.copy()
    end[..., 20:40, 20:40] = 255
    inputs = final.prepare_inputs(torch.from_numpy(start), torch.from_numpy(end))
    with torch.no_grad():
        assert torch.equal(final.eval()(*inputs), from_ckpt.eval()(*inputs))
    prediction = final.predict(start[0].transpose(1, 2, 0).copy(), end[0].transpose(1, 2, 0).copy())
    assert prediction.mask.shape == (80, 80)


def test_sigterm_saves_a_checkpoint_and_resume_matches_an_uninterrupted_run(data: Path, tmp_path: Path) -> None:
    overrides = [f"data.train={data}", "data.val=null", "train.max_steps=6", "train.checkpointing_steps=4",
                 "train.lr=2e-3", "train.lr_scheduler=cosine", "data.num_workers=2", "train.log_with=none",
                 "data.augment.hflip=0.5", "data.augment.brightness=0.2", *FAST[:2], *FAST[3:]]
    straight = run_training(load_train_config(None, [*overrides, f"output_dir={tmp_path / 'a'}"]))
    assert straight.step == 6 and straight.interrupted is None
    _reset_accelerate()

    def send_sigterm(step: int) -> None:
        if step == 3:
            os.kill(os.getpid(), signal.SIGTERM)

    stopped = run_training(load_train_config(None, [*overrides, f"output_dir={tmp_path / 'b'}"]), step_hook=send_sigterm)
    assert stopped.interrupted == "SIGTERM" and stopped.step == 3
    assert _checkpoints(tmp_path / "b") == {"checkpoint-3"} and not (tmp_path / "b" / "final").exists()
    _reset_accelerate()
    resumed = run_training(load_train_config(None, [*overrides, f"output_dir={tmp_path / 'b'}", "train.resume=latest"]))
    assert resumed.step == 6 and resumed.resumed_from.endswith("checkpoint-3")
    assert _checkpoints(tmp_path / "b") == {"checkpoint-3", "checkpoint-4", "checkpoint-6"}
    # Step 3 is inside a data segment (reseed every 4 steps): the stream replayed to the exact sample.
    assert _tensors_equal(tmp_path / "a" / "final", tmp_path / "b" / "final")
    assert _tensors_equal(tmp_path / "b" / "final", tmp_path / "b" / "best")  # no validation: best = final


def test_nan_loss_is_an_error_naming_step_and_samples(data: Path, tmp_path: Path) -> None:
    from slotnet.model import SlotNetConfig

    broken = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64))
    with torch.no_grad():
        broken.prompt_projection.weight.fill_(float("nan"))
    broken.save_pretrained(tmp_path / "nan_model")
    cfg = load_train_config(None, [f"data.train={data}", f"model.init_from={tmp_path / 'nan_model'}",
                                   f"output_dir={tmp_path / 'run'}", "train.log_with=none", *FAST])
    with pytest.raises(NonFiniteLossError) as info:
        run_training(cfg)
    message = str(info.value)
    assert "at step 1" in message
    keys = re.search(r"samples (\S+), (\S+);", message)
    assert keys is not None
    # The named samples are real keys of the training data.
    import webdataset as wds
    from slotnet.triplets import resolve_shards

    all_keys = {s["__key__"] for s in wds.WebDataset(resolve_shards(data, "train"), shardshuffle=False)}
    assert {keys.group(1), keys.group(2)} <= all_keys
    assert isinstance(info.value, UserError)


def test_empty_val_split_warns_and_best_is_final(tmp_path: Path) -> None:
    only_train = write_toy_dataset(tmp_path / "only_train", splits=("train",), per_shard=4, size=48)
    run = tmp_path / "run"
    result = run_training(load_train_config(None, [f"data.train={only_train}", f"data.val={only_train}",
                                                   f"output_dir={run}", "train.max_steps=2", "train.log_with=none",
                                                   *FAST]))
    assert result.val is None
    assert "empty val split: validation is skipped and best/ = final/" in (run / "train.log").read_text()
    assert _tensors_equal(run / "final", run / "best")


def test_bad_config_values_are_user_errors(data: Path, tmp_path: Path) -> None:
    with pytest.raises(UserError, match="data.train is not set"):
        run_training(load_train_config(None, [f"output_dir={tmp_path}"]))
    with pytest.raises(UserError, match="train.resume: .* is not a checkpoint folder"):
        run_training(load_train_config(None, [f"data.train={data}", f"output_dir={tmp_path}",
                                              f"train.resume={tmp_path}", *FAST]))
    with pytest.raises(UserError, match="unknown config key 'train.max_step'"):
        load_train_config(None, ["train.max_step=3"])
