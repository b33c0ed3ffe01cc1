"""The full build on tiny save_pretrained folders of every generative backend, and `datagen backends` truth."""
from __future__ import annotations

import json
import tarfile
from pathlib import Path

import numpy as np
import pytest

from datagen.cli import main
from slotnet.imageio import decode_image
from tests.helpers.paths import EXAMPLE_MANIFESTS

pytestmark = pytest.mark.usefixtures("torch_one_thread")
TASK = "mug on coaster"


def model_overrides(m: dict[str, Path]) -> list[str]:
    return [f"removal.model={m['inpaint']}", f"prompts.model={m['llama']}", f"outpaint.model={m['base']}",
            f"outpaint.controlnet_inpaint={m['cn_inpaint']}", f"outpaint.controlnet_depth={m['cn_depth']}",
            f"outpaint.depth_model={m['zoe']}", f"outpaint.refine_model={m['inpaint']}"]


def read_samples(out: Path) -> dict[str, dict[str, bytes]]:
    samples: dict[str, dict[str, bytes]] = {}
    for shard in sorted(out.glob("*.tar")):
        with tarfile.open(shard) as tar:
            for member in tar.getmembers():
                key, field = member.name.split(".", 1)
                samples.setdefault(key, {})[field] = tar.extractfile(member).read()
    return samples


def test_done_when_command(tmp_path: Path, tiny_models: dict[str, Path]) -> None:
    m = tiny_models
    out = tmp_path / "D"
    argv = ["build", "--task", TASK, "--out", str(out), "canvas.size=128", "num_sources=2", "per_slot=2",
            "removal.backend=sdxl", f"removal.model={m['inpaint']}", "removal.steps=2",
            "prompts.backend=llama", f"prompts.model={m['llama']}", "prompts.max_new_tokens=12", "prompts.min_new_tokens=4",
            "outpaint.backend=sdxl", f"outpaint.model={m['base']}", f"outpaint.controlnet_inpaint={m['cn_inpaint']}",
            f"outpaint.controlnet_depth={m['cn_depth']}", f"outpaint.depth_model={m['zoe']}",
            f"outpaint.refine_model={m['inpaint']}", "outpaint.steps=2", "--no-progress"]
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    samples = read_samples(out)
    assert manifest["skipped_count"] == 0 and len(samples) == manifest["triplets"] >= 4
    for key, fields in samples.items():
        meta = json.loads(fields["json"])
        assert meta["backends"] == {"source": "procedural", "removal": "sdxl", "prompts": "llama", "outpaint": "sdxl"}
        assert meta["models"] == {"removal": str(m["inpaint"]), "prompts": str(m["llama"]), "outpaint": str(m["base"])}
        assert meta["outpaint"]["model_paths"]["depth_model"] == str(Path(m["zoe"]).resolve())
        assert meta["removal"]["steps"] == 2 and meta["outpaint"]["steps"] == 2
        assert meta["prompt_info"]["fallback"] == "template"  # random weights: garbage -> template, recorded
        start, end = decode_image(fields["start.jpg"], key), decode_image(fields["end.jpg"], key)
        assert start.shape == end.shape == (128, 128, 3)
        assert np.abs(start.astype(int) - end.astype(int)).max(axis=2).mean() < 40  # same background


def backends_report(capsys: pytest.CaptureFixture, *overrides: str) -> dict[str, str]:
    assert main(["backends", *overrides]) == 0
    lines = capsys.readouterr().out.splitlines()
    return {line.split(":")[0]: line for line in lines if not line.startswith(" ")}


def test_backends_tells_the_truth(capsys: pytest.CaptureFixture, tiny_models: dict[str, Path], tmp_path: Path) -> None:
    procedural = backends_report(capsys, *model_overrides(tiny_models))
    assert procedural["removal"].startswith("removal: auto -> oracle")  # rendered sources know the true start image
    examples = EXAMPLE_MANIFESTS
    photos = ["source.backend=coco", f"source.coco={examples / 'coco_mug_on_coaster.json'}", f"source.images={examples / 'images'}"]
    plain = backends_report(capsys, *photos)
    assert plain["source"] == "source: coco (requested)"
    assert "auto -> opencv" in plain["removal"] and "sdxl unavailable: removal.model is not set" in plain["removal"]
    assert "auto -> template" in plain["prompts"] and "auto -> procedural" in plain["outpaint"]
    with_models = backends_report(capsys, *photos, *model_overrides(tiny_models))
    assert with_models["removal"].startswith("removal: auto -> sdxl")
    assert with_models["prompts"].startswith("prompts: auto -> llama")
    assert with_models["outpaint"].startswith("outpaint: auto -> sdxl")
    # one missing path is enough to fall back, and the line says which key
    broken = [o for o in model_overrides(tiny_models) if not o.startswith("outpaint.controlnet_depth")]
    broken.append(f"outpaint.controlnet_depth={tmp_path / 'nowhere'}")
    report = backends_report(capsys, *photos, *broken)
    assert "auto -> procedural" in report["outpaint"] and "outpaint.controlnet_depth" in report["outpaint"]
