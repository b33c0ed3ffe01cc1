"""Real processes: two ranks on CPU (gloo, through torchrun = what `accelerate launch` starts), and a
SIGTERM to a running `python -m train` that must save a checkpoint before exiting."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from safetensors.torch import load_file

from slotnet.evaluate import evaluate

FAST = ["model.image_size=64", "train.batch_size=2", "data.shuffle_buffer=8", "data.shuffle_initial=4",
        "train.log_steps=1", "train.image_steps=0", "train.lr_warmup_steps=1"]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from datagen.cli import main as datagen_main

    out = tmp_path_factory.mktemp("data") / "slots"
    # Small shards so that both ranks get train shards of their own.
    code = datagen_main(["build", "--task", "egg in egg carton", "--task", "cup on coaster", "--out", str(out),
                         "--no-progress", "canvas.size=64", "num_sources=3", "per_slot=1", "splits.val=0.34",
                         "splits.test=0.0", "shards.max_samples=6"])
    assert code == 0
    return out


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = "1"
    env.pop("RANK", None)
    env.pop("WORLD_SIZE", None)
    return env


def _read_keys(run: Path, rank: int) -> list[tuple[int, int, list[str]]]:
    rows = []
    for line in (run / "keys" / f"rank-{rank}.txt").read_text().splitlines():
        step, index, *keys = line.split()
        rows.append((int(step), int(index), keys))
    return rows


def _free_port() -> int:
    """A TCP port nobody listens on now (a fixed one collides with another suite running on the machine)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_two_cpu_processes_stay_in_step_on_disjoint_data_and_resume(data: Path, tmp_path: Path) -> None:
    manifest = json.loads((data / "manifest.json").read_text())
    assert sum(s["split"] == "train" for s in manifest["shards"]) >= 2
    run = tmp_path / "run"
    base = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", str(_free_port()),
            "-m", "train", "slotnet", f"data.train={data}", f"data.val={data}", f"output_dir={run}",
            "data.num_workers=1", "train.checkpointing_steps=2", "train.validation_steps=2", "train.record_keys=true",
            "train.log_with=none", *FAST]
    first = subprocess.run([*base, "train.max_steps=3"], env=_env(), capture_output=True, text=True, timeout=150)
    assert first.returncode == 0, first.stderr[-3000:]
    second = subprocess.run([*base, "train.max_steps=4", "train.resume=latest"], env=_env(), capture_output=True,
                            text=True, timeout=150)
    assert second.returncode == 0, second.stderr[-3000:]

    log_text = (run / "train.log").read_text()
    assert "2 process(es)" in log_text and "resumed from" in log_text and "data position restored" in log_text
    rows = [_read_keys(run, rank) for rank in (0, 1)]
    # In step: both ranks consumed micro-batches 0..3 at steps 1..4, resumed run included.
    assert [(s, i) for s, i, _ in rows[0]] == [(1, 0), (2, 1), (3, 2), (4, 3)]
    assert [(s, i) for s, i, _ in rows[1]] == [(1, 0), (2, 1), (3, 2), (4, 3)]
    keys = [{k for _, _, ks in r for k in ks} for r in rows]
    assert keys[0] and keys[1] and not keys[0] & keys[1], "ranks must read disjoint shards"

    ckpt = run / "checkpoint-4"
    assert {"random_states_0.pkl", "random_states_1.pkl", "model", "optimizer.bin"} <= {p.name for p in ckpt.iterdir()}
    state = json.loads((ckpt / "train_state.json").read_text())
    assert state["world_size"] == 2 and [d["batches"] for d in state["data"]] == [4, 4]
    for folder in (run / "final", ckpt / "model"):  # no DDP "module." prefix in what is saved as a model
        weights = load_file(folder / "model.safetensors")
        assert weights and not any(k.startswith("module.") for k in weights)
    assert "Removed shared tensor" not in first.stdout + first.stderr + second.stdout + second.stderr

    # Validation split over two ranks: every val sample once, and the score slotnet evaluate gives.
    val_count = sum(s["count"] for s in manifest["shards"] if s["split"] == "val")
    scores = json.loads((run / "best" / "val_scores.json").read_text())
    assert scores["n"] == val_count
    reference = evaluate([str(data)], checkpoints=[run / "best"], baselines="none", split="val")
    # within 0.1 points: the ranks ran with 1 thread, this process may use more (float rounding).
    assert scores["iou"] == pytest.approx(reference["datasets"][str(data)]["methods"]["slotnet:best"]["iou"], abs=0.1)


def test_sigterm_to_a_running_training_saves_a_checkpoint(data: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "train", "slotnet", f"data.train={data}", f"output_dir={run}",
           "train.max_steps=100000", "train.checkpointing_steps=10000", "data.num_workers=1", *FAST]
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        log_file = run / "train.log"
        while time.time() < deadline:
            if log_file.is_file() and "step 2/100000" in log_file.read_text():
                break
            assert proc.poll() is None, proc.stderr.read()[-3000:]
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 143
    checkpoints = [p for p in run.iterdir() if p.name.startswith("checkpoint-")]
    assert len(checkpoints) == 1
    step = int(checkpoints[0].name.split("-")[1])
    assert step >= 2 and json.loads((checkpoints[0] / "train_state.json").read_text())["step"] == step
    assert f"stopped by SIGTERM at step {step}" in log_file.read_text()
    assert not (run / "final").exists()
