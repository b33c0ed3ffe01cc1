"""Two concurrent ``train slotnet`` processes on one ``output_dir``: the second stops with one line, exit 2."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from train.testing import write_toy_dataset

REPO = Path(__file__).resolve().parents[2]
FAST = ["model.image_size=64", "train.batch_size=2", "data.num_workers=0", "data.shuffle_buffer=4", "data.shuffle_initial=2",
        "data.val=null", "train.max_steps=2", "train.checkpointing_steps=2", "train.log_with=none", "train.image_steps=0"]


def test_a_second_run_on_the_same_output_dir_exits_2_naming_the_first(tmp_path: Path) -> None:
    write_toy_dataset(tmp_path / "data", splits=("train",), per_shard=4, size=64)
    run = tmp_path / "run"
    argv = [sys.executable, "-m", "train", "slotnet", f"data.train={tmp_path / 'data'}", f"output_dir={run}", *FAST]
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    lock = run / ".train-rank0.lock"
    first = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (lock.is_file() and lock.read_text().strip() == str(first.pid)):
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline, f"{lock} never named pid {first.pid}"
            time.sleep(0.05)
        os.kill(first.pid, signal.SIGSTOP)  # the first run holds the lock for as long as the second runs
        try:
            second = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)
        finally:
            os.kill(first.pid, signal.SIGCONT)
        assert second.returncode == 2, second.stderr
        assert second.stderr.strip().splitlines() == [
            f"error: output_dir {run}: another training run (pid {first.pid}) is writing there ({lock}); "
            "wait for it to finish or use another folder"]
        out, err = first.communicate(timeout=240)
        assert first.returncode == 0, err
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert (run / "final" / "model.safetensors").is_file() and (run / "checkpoint-2").is_dir()
