"""Progress bars with ETA on stderr for `slotnet evaluate` and `slerp evaluate`; --quiet turns them off."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from slotnet.progress import progress_bar


def test_the_helper_counts_and_a_disabled_bar_prints_nothing(capsys: pytest.CaptureFixture) -> None:
    bar = progress_bar(4, "job", "item")
    for _ in range(4):
        bar.update(1)
    bar.close()
    err = capsys.readouterr().err
    assert "job" in err and "4/4" in err and "item/s" in err and "100%" in err
    assert [x for x in progress_bar(3, "job", "item", enabled=False, iterable="abc")] == ["a", "b", "c"]
    assert capsys.readouterr().err == ""


@pytest.fixture(scope="module")
def eval_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from datagen.cli import main as datagen_main

    out = tmp_path_factory.mktemp("eval") / "D"
    assert datagen_main(["build", "--task", "egg in egg carton", "--out", str(out), "--no-progress", "canvas.size=96",
                         "num_sources=4", "per_slot=1", "splits.val=0.0", "splits.test=0.5"]) == 0
    return out


def test_slotnet_evaluate_shows_a_bar_with_the_manifest_total(eval_data: Path, capsys: pytest.CaptureFixture) -> None:
    import json

    from slotnet.cli import main

    total = sum(s["count"] for s in json.loads((eval_data / "manifest.json").read_text())["shards"] if s["split"] == "test")
    capsys.readouterr()
    assert main(["evaluate", "--data", str(eval_data), "--baselines", "image-diff"]) == 0
    err = capsys.readouterr().err
    assert re.search(rf"evaluate D: 100%.*\b{total}/{total}\b.*pair/s", err), err  # total known: an ETA while running
    assert main(["evaluate", "--data", str(eval_data), "--baselines", "image-diff", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_slerp_evaluate_shows_a_bar_per_scene(tmp_path: Path, capsys: pytest.CaptureFixture,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    import tqdm

    from slerp.cli import main

    class EveryUpdate(tqdm.tqdm):
        """The project's bar, printing on every update: a scene can take less than its 0.5 s refresh interval."""

        def __init__(self, *args: object, **kwargs: object) -> None:
            kwargs["mininterval"] = 0
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(tqdm, "tqdm", EveryUpdate)

    assert main(["benchmark", "--out", str(tmp_path / "scenes"), "--setting", "view", "--n", "2"]) == 0
    capsys.readouterr()
    argv = ["evaluate", "--scenes", str(tmp_path / "scenes"), "--json", str(tmp_path / "m.json"), "--human-masks", "given"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert re.search(r"slerp evaluate:  50%.* 1/2 \[\d\d:\d\d<\d\d:\d\d", err), err  # elapsed < ETA
    assert re.search(r"slerp evaluate: 100%.* 2/2 ", err), err
    one_scene = next((tmp_path / "scenes").iterdir())
    assert main(["evaluate", "--scenes", str(one_scene), "--json", str(tmp_path / "q.json"), "--human-masks", "given",
                 "--quiet"]) == 0
    assert "slerp evaluate" not in capsys.readouterr().err
