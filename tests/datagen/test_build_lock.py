"""Two concurrent ``datagen build`` processes on one ``--out``: one builds, the other stops with one line."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def cli_env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}


def wait_for_holder(lock: Path, process: subprocess.Popen, timeout_s: float = 120) -> None:
    """Until ``lock`` names ``process``'s pid (it holds the lock), or fail with its output."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if lock.is_file() and lock.read_text().strip() == str(process.pid):
            return
        if process.poll() is not None:
            pytest.fail(f"the first process ended before it took the lock: {process.communicate()}")
        time.sleep(0.05)
    pytest.fail(f"{lock} never named pid {process.pid}")


def test_a_second_build_on_the_same_out_exits_2_naming_the_first(tmp_path: Path) -> None:
    out = tmp_path / "D"
    argv = [sys.executable, "-m", "datagen", "build", "--task", "egg in egg carton", "--out", str(out),
            "num_sources=2", "per_slot=1", "canvas.size=96", "--no-progress"]
    first = subprocess.Popen(argv, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_holder(out / ".datagen-rank0.lock", first)
        os.kill(first.pid, signal.SIGSTOP)  # the first build holds the lock for as long as the second runs
        try:
            second = subprocess.run(argv, env=cli_env(), capture_output=True, text=True, timeout=120)
        finally:
            os.kill(first.pid, signal.SIGCONT)
        assert second.returncode == 2, second.stderr
        assert second.stderr.splitlines() == [
            f"error: --out {out}: another datagen build (pid {first.pid}) is writing there "
            f"({out / '.datagen-rank0.lock'}); wait for it to finish or use another folder"]
        _, err = first.communicate(timeout=120)
        assert first.returncode == 0, err
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["skipped_count"] == 0 and manifest["triplets"] >= 2
    assert sorted(p.name for p in out.glob("*.tar")) == sorted(s["name"] for s in manifest["shards"])
    rerun = subprocess.run(argv, env=cli_env(), capture_output=True, text=True, timeout=120)  # the lock went with the process
    assert rerun.returncode == 0, rerun.stderr
