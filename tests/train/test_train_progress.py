"""The training step bar (main process, train.progress / --quiet) and train.log_with: any accelerate tracker."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from slotnet.errors import UserError
from train.setup import resolve_trackers
from train.testing import write_toy_dataset

FAST = ["model.image_size=64", "train.batch_size=2", "data.num_workers=0", "data.shuffle_buffer=4", "data.shuffle_initial=2",
        "data.val=null", "train.max_steps=3", "train.checkpointing_steps=3", "train.log_with=none", "train.image_steps=0"]


@pytest.mark.usefixtures("torch_one_thread")
def test_training_shows_a_step_bar_and_quiet_hides_it(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from train.cli import main

    data = write_toy_dataset(tmp_path / "data", splits=("train",), per_shard=4, size=64)
    capsys.readouterr()
    assert main(["slotnet", f"data.train={data}", f"output_dir={tmp_path / 'a'}", *FAST]) == 0
    err = capsys.readouterr().err
    assert re.search(r"train: 100%.*\b3/3\b.*step/s.*loss=\d", err), err
    assert main(["slotnet", "--quiet", f"data.train={data}", f"output_dir={tmp_path / 'b'}", *FAST]) == 0
    assert "step/s" not in capsys.readouterr().err


def test_log_with_takes_any_accelerate_tracker(monkeypatch: pytest.MonkeyPatch) -> None:
    import accelerate.tracking

    assert resolve_trackers("none") is None and resolve_trackers(None) is None
    assert resolve_trackers("tensorboard") == "tensorboard"
    assert resolve_trackers(["tensorboard", "all"]) == "tensorboard,all"
    with pytest.raises(UserError, match=r"^train.log_with: unknown tracker 'tensorbored' \(accelerate trackers: .*wandb"):
        resolve_trackers("tensorbored")
    monkeypatch.setattr(accelerate.tracking, "get_available_trackers", lambda: [])
    with pytest.raises(UserError, match=r"^train.log_with: the mlflow tracker is not installed here \(pip install mlflow"):
        resolve_trackers("tensorboard,mlflow".split(",")[1])
