"""The training loop, in process: CLI run + resume (checkpoint names, continued steps), exact resume
after SIGTERM, exports, NaN error, empty validation split; and its parts on their own: one training
step, validation (= `slotnet evaluate`), checkpoints as models and their pruning. Tiny 64 px models."""
from __future__ import annotations

import json
import logging
import os
import re
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import webdataset as wds
from safetensors.torch import load_file

from slotnet.cli import main as slotnet_main
from slotnet.errors import UserError
from slotnet.evaluate import evaluate
from slotnet.framing import FramedSlotNet
from slotnet.imageio import read_image, write_image
from slotnet.model import SlotNet
from slotnet.sheet import GUTTER_PX, HEADER_PX
from slotnet.triplets import resolve_shards
from tests.helpers.paths import REPO_ROOT
from train import checkpointing
from train.checkpointing import MODEL_DIR, STATE_FILE, list_checkpoints, save_checkpoint
from train.cli import load_train_config
from train.cli import main as train_main
from train.loop import NonFiniteLossError, run_training, train_step
from train.setup import setup_run
from train.testing import boosted_tiny_slotnet, toy_triplet, write_toy_dataset
from train.validation import resolve_validation_data, score_rank, validate

REPO = REPO_ROOT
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
    cell = 64 + 2 * GUTTER_PX  # start | prompt | prediction | truth, each drawn 1:1 under a header
    assert read_image(run / "images" / "step-0000004.png").shape == (HEADER_PX + cell, 4 * cell, 3)
    assert json.loads((run / "best" / "val_scores.json").read_text())["step"] in (2, 4)
    for folder in ("final", "best"):
        assert {"config.json", "model.safetensors"} <= {p.name for p in (run / folder).iterdir()}
    saved = (run / "config.yaml").read_text()
    assert "max_steps: 4" in saved and "image_size: 64" in saved
    state = json.loads((run / "checkpoint-4" / "train_state.json").read_text())
    assert state["step"] == 4 and state["data"][0]["batches"] == 4
    # The model of a checkpoint is a Slot-Net folder, not accelerate's raw (prefixed, tied) weights.
    assert {"config.json", "model.safetensors"} <= {p.name for p in (run / "checkpoint-4" / MODEL_DIR).iterdir()}
    assert not (run / "checkpoint-4" / "model.safetensors").exists()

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
    from_ckpt = SlotNet.from_pretrained(run / "checkpoint-7" / MODEL_DIR)
    assert _tensors_equal(run / "final", run / "checkpoint-7" / MODEL_DIR)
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
    log_text = (run / "train.log").read_text()
    assert "empty val split: validation is skipped and best/ = final/" in log_text
    assert "no validation score (data.val" in log_text and "is a copy of final/" in log_text
    assert "best step -1" not in log_text and "-1.00" not in log_text
    assert _tensors_equal(run / "final", run / "best")


def test_bad_config_values_are_user_errors(data: Path, tmp_path: Path) -> None:
    with pytest.raises(UserError, match="data.train is not set"):
        run_training(load_train_config(None, [f"output_dir={tmp_path}"]))
    with pytest.raises(UserError, match="train.resume: .* is not a checkpoint folder"):
        run_training(load_train_config(None, [f"data.train={data}", f"output_dir={tmp_path}",
                                              f"train.resume={tmp_path}", *FAST]))
    with pytest.raises(UserError, match="unknown config key 'train.max_step'"):
        load_train_config(None, ["train.max_step=3"])


# --------------------------------------------------------------------------------------------------
# the parts on their own
# --------------------------------------------------------------------------------------------------


def _save_boosted(folder: Path) -> Path:
    """A tiny 64 px Slot-Net with non-trivial masks (as model.init_from)."""
    boosted_tiny_slotnet(image_size=64, patch_size=8).save_pretrained(folder)
    return folder


def test_validation_is_exactly_slotnet_evaluate(tmp_path: Path) -> None:
    """80 px triplets for a 64 px model: validation scores at the original resolution, like evaluate."""
    def corrupt(key: str, sample: dict[str, Any]) -> dict[str, Any] | None:
        return {**sample, "start.jpg": b"not a jpeg"} if key == "s1_003" else None

    data = write_toy_dataset(tmp_path / "d", splits=("train", "val"), per_shard=10, size=80, corrupt=corrupt)
    model = boosted_tiny_slotnet(image_size=64, patch_size=8)
    val, why = resolve_validation_data(str(data), "val", None)
    assert val is not None and why == "" and val.expected == 10
    scores = validate(model, val)
    # evaluate frames a checkpoint as trained and refines its mask (slotnet.refine): validation does the same
    reference = evaluate([str(data)], checkpoints=[("m", FramedSlotNet(model, "none"))], baselines="none", split="val")
    entry = reference["datasets"][str(data)]
    expected = entry["methods"]["slotnet:m"]
    assert scores["n"] == expected["n"] == 9 and scores["skipped"] == entry["skipped"]["count"] == 1
    for name in ("iou", "f1", "precision", "recall"):
        assert scores[name] == pytest.approx(expected[name], abs=1e-9), name
    assert 0.5 < scores["iou"] < 99.5  # the boosted random model's masks are neither empty nor full

    # Two ranks score disjoint halves; their sums are the whole split's.
    halves = [score_rank(model, val, rank, 2) for rank in (0, 1)]
    assert torch.allclose(halves[0] + halves[1], score_rank(model, val), rtol=0, atol=1e-9)
    assert [int(h[4]) for h in halves] == [5, 4]
    two = validate(model, val, 0, 2, reduce_sum=lambda t: halves[0] + halves[1])
    assert two["iou"] == pytest.approx(scores["iou"], abs=1e-9)

    # data.val_max_samples: the first N samples of the split (bad ones included), all ranks together.
    capped, _ = resolve_validation_data(str(data), "val", 4)
    assert {k: validate(model, capped)[k] for k in ("n", "skipped")} == {"n": 3, "skipped": 1}
    with pytest.raises(UserError, match="data.val: .*no_such"):
        resolve_validation_data(str(tmp_path / "no_such_*.tar"), "val", None)


def test_train_validation_iou_equals_evaluate_and_checkpoint_predicts(tmp_path: Path, capfd: pytest.CaptureFixture,
                                                                      caplog: pytest.LogCaptureFixture) -> None:
    """`slotnet predict --checkpoint R/checkpoint-20/model` works after 20 steps, and val IoU == evaluate IoU.

    ``output_dir`` is two missing folders deep (created like mkdir -p).
    """
    data = write_toy_dataset(tmp_path / "d", splits=("train", "val"), per_shard=8, size=80)
    run = tmp_path / "new" / "nested" / "run"
    caplog.set_level(logging.WARNING)
    code = train_main(["slotnet", "--config", str(CPU_TINY), f"data.train={data}", f"data.val={data}", f"output_dir={run}",
                       f"model.init_from={_save_boosted(tmp_path / 'init')}", "model.prompt=diff",
                       "model.prompt_projection=linear", "train.lr=1e-5",
                       "train.max_steps=20", "train.checkpointing_steps=20", "train.validation_steps=20",
                       "train.log_with=none", *FAST])
    assert code == 0
    assert _checkpoints(run) == {"checkpoint-20"}
    # No raw accelerate copy of the model, so no "Removed shared tensor ... This should be OK" either.
    assert "Removed shared tensor" not in capfd.readouterr().err
    assert not any("Removed shared tensor" in record.getMessage() for record in caplog.records)

    start, end, _ = toy_triplet(np.random.default_rng(5), 72)
    write_image(tmp_path / "start.png", start)
    write_image(tmp_path / "end.png", end)
    assert slotnet_main(["predict", "--checkpoint", str(run / "checkpoint-20" / MODEL_DIR), "--start",
                         str(tmp_path / "start.png"), "--end", str(tmp_path / "end.png"), "--out", str(tmp_path / "m.png")]) == 0
    assert (tmp_path / "m.png").is_file()
    assert _tensors_equal(run / "checkpoint-20" / MODEL_DIR, run / "final")

    logged = json.loads((run / "best" / "val_scores.json").read_text())
    assert logged["step"] == 20 and logged["n"] == 8
    reference = evaluate([str(data)], checkpoints=[run / "final"], baselines="none", split="val")
    expected = reference["datasets"][str(data)]["methods"]["slotnet:final"]
    # within 0.1 points is the contract; same model, same threads, same predict path and batching: exact here.
    assert logged["iou"] == pytest.approx(expected["iou"], abs=1e-6) and logged["f1"] == pytest.approx(expected["f1"], abs=1e-6)
    assert 0.0 < expected["iou"] < 99.5  # non-trivial masks: the equality is not 0 == 0
    assert re.search(rf"step 20 validation: IoU {expected['iou']:.2f} F1 {expected['f1']:.2f} over 8 images",
                     (run / "train.log").read_text())


def _setup(data: Path, run: Path, *extra: str) -> Any:
    return setup_run(load_train_config(None, [f"data.train={data}", "data.val=null", f"output_dir={run}", "train.log_with=none",
                                              "train.max_steps=10", *FAST, *extra]))


def test_one_training_step_moves_only_trainable_weights_and_the_data_position(tmp_path: Path) -> None:
    data = write_toy_dataset(tmp_path / "d", splits=("train",), per_shard=8, size=64)
    run = _setup(data, tmp_path / "run", "train.gradient_accumulation_steps=2", "train.lr=1e-3")
    before = {name: p.detach().clone() for name, p in run.unwrapped.named_parameters()}
    out = train_step(run)
    assert out.step == run.state.step == 1 and run.data_state.batches == 2
    assert run.state.samples_seen == 4 and out.low_res.shape == (2, 1, 16, 16)
    assert set(out.losses) == {"loss", "dice", "bce"} and all(np.isfinite(v) for v in out.losses.values())
    changed = {name for name, p in run.unwrapped.named_parameters() if not torch.equal(p, before[name])}
    trainable = {name for name, p in run.unwrapped.named_parameters() if p.requires_grad}
    assert changed and changed <= trainable
    assert not any(name.startswith("sam.prompt_encoder.") for name in changed)
    run.accelerator.end_training()


def _complete(run_dir: Path) -> list[int]:
    return [step for step, path in list_checkpoints(run_dir)
            if (path / STATE_FILE).is_file() and (path / MODEL_DIR / "model.safetensors").is_file()]


def test_checkpoints_are_pruned_only_after_a_new_one_is_complete(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    data = write_toy_dataset(tmp_path / "d", splits=("train",), per_shard=8, size=64)
    run_dir = tmp_path / "run"
    run = _setup(data, run_dir)
    accelerator, limit = run.accelerator, 2
    complete_at_removal: list[int] = []
    remove = checkpointing.remove_folder

    def recording_remove(path: Path) -> None:
        complete_at_removal.append(len(_complete(run_dir)))
        remove(path)

    monkeypatch.setattr(checkpointing, "remove_folder", recording_remove)
    for step in (1, 2, 3):
        run.state.step = step
        save_checkpoint(accelerator, run_dir, step, run.state, run.data_state, limit)
        assert _complete(run_dir) == {1: [1], 2: [1, 2], 3: [2, 3]}[step]
    assert complete_at_removal == [3]  # the new one was complete before the oldest went

    # The checkpoint's model is the run's model, exactly.
    saved = SlotNet.from_pretrained(run_dir / "checkpoint-3" / MODEL_DIR)
    assert all(torch.equal(a, b) for a, b in zip(saved.state_dict().values(), run.unwrapped.state_dict().values(), strict=True))

    # A save that fails half-way (disk full, killed ...) leaves the earlier checkpoints as they were.
    real_save_state = accelerator.save_state

    def failing_save_state(output_dir: str) -> None:
        Path(output_dir).mkdir(parents=True, exist_ok=True)
        (Path(output_dir) / "optimizer.bin").write_bytes(b"half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(accelerator, "save_state", failing_save_state)
    with pytest.raises(OSError, match="No space left"):
        save_checkpoint(accelerator, run_dir, 4, run.state, run.data_state, limit)
    assert _complete(run_dir) == [2, 3] and [step for step, _ in list_checkpoints(run_dir)] == [2, 3]
    assert (run_dir / "checkpoint-4.partial").is_dir()  # never listed, never resumed from
    monkeypatch.setattr(accelerator, "save_state", real_save_state)
    save_checkpoint(accelerator, run_dir, 4, run.state, run.data_state, limit)
    assert _complete(run_dir) == [3, 4] and sorted(p.name for p in run_dir.iterdir() if "checkpoint" in p.name) == [
        "checkpoint-3", "checkpoint-4"]  # the .partial of the failed save is gone too
    assert min(complete_at_removal) >= limit
    run.accelerator.end_training()


def test_mixed_precision_auto_is_fp32_on_cpu_and_follows_the_device_rules(monkeypatch: pytest.MonkeyPatch) -> None:
    from slotnet import devices
    from train.setup import resolve_mixed_precision

    for native in (True, False):
        monkeypatch.setattr(devices, "_this_cpu_has_native_bf16", lambda native=native: native)
        assert resolve_mixed_precision("auto", use_cpu=True) == "no"  # even on a CPU with native bf16: the CPU recipe
        assert resolve_mixed_precision("no", use_cpu=True) == "no"
        with pytest.raises(UserError, match="train.mixed_precision fp16"):
            resolve_mixed_precision("fp16", use_cpu=True)
        assert resolve_mixed_precision("bf16", use_cpu=True) == "bf16"  # emulated (one warning) where not native


def test_resume_refuses_a_checkpoint_of_another_model(tmp_path: Path) -> None:
    data = write_toy_dataset(tmp_path / "d", splits=("train",), per_shard=8, size=64)
    run = _setup(data, tmp_path / "run")
    save_checkpoint(run.accelerator, run.output_dir, 1, run.state, run.data_state, None)
    run.accelerator.end_training()
    _reset_accelerate()
    with pytest.raises(UserError, match="checkpoint-1/model holds a different model"):
        _setup(data, tmp_path / "run", "model.prompt=end", "train.resume=latest")
