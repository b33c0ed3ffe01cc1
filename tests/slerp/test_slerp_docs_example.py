"""The Python API example of docs/slerp.md runs as written on a scene folder."""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

import tests.slerp.synthetic_tabletop as synth

DOC = Path(__file__).resolve().parents[2] / "docs" / "slerp.md"


def test_python_api_example_runs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 1 and "from slerp import Placer" in blocks[0]
    scene = tmp_path / "scenes" / "view_0000"
    synth.write_scene(scene, slot_index=2, seed=0, video=True)
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(blocks[0], str(DOC), "exec"), {})
    finally:
        os.chdir(cwd)
    printed = capsys.readouterr().out
    assert "no transform" not in printed.splitlines()[0] and (tmp_path / "placement_out" / "result.json").is_file()
