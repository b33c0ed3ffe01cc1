"""`slotnet evaluate` on a real `datagen build` output folder (canvas.size=128): the test split of
its manifest, checked against an independent read of the shards (tarfile + cv2 + numpy)."""
from __future__ import annotations

import json
import subprocess
import sys
import tarfile
from pathlib import Path

import cv2
import numpy as np
import pytest

TASK = "egg in egg carton"


@pytest.fixture(scope="module")
def build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("datagen") / "egg"
    exe = Path(sys.executable).with_name("datagen")
    proc = subprocess.run([str(exe), "build", "--task", TASK, "--out", str(out), "canvas.size=128", "source.size=128",
                           "num_sources=2", "per_slot=1", "splits.val=0", "splits.test=0.5", "--no-progress"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return out


def _gray(data: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE).astype(np.int32)


def _independent_image_diff(shards: list[Path], threshold: int = 50) -> tuple[int, float, float]:
    """(n, mean IoU %, mean F1 %) of gray |start - end| > threshold, reading the tars directly."""
    ious, f1s = [], []
    for shard in shards:
        samples: dict[str, dict[str, bytes]] = {}
        with tarfile.open(shard) as tar:
            for member in tar.getmembers():
                key, _, field = member.name.partition(".")
                samples.setdefault(key, {})[field] = tar.extractfile(member).read()
        for fields in samples.values():
            start, end, mask = (_gray(fields[name]) for name in ("start.jpg", "end.jpg", "mask.png"))
            pred = np.abs(start - end) > threshold
            gt = mask > 127
            inter, total = int((pred & gt).sum()), int(pred.sum()) + int(gt.sum())
            ious.append(1.0 if total == 0 else inter / (total - inter))
            f1s.append(1.0 if total == 0 else 2 * inter / total)
    return len(ious), 100 * float(np.mean(ious)), 100 * float(np.mean(f1s))


def test_evaluate_datagen_build_test_split(build: Path, tmp_path: Path) -> None:
    from slotnet.cli import main as slotnet_main

    manifest = json.loads((build / "manifest.json").read_text())
    test_shards = [build / s["name"] for s in manifest["shards"] if s["split"] == "test"]
    expected_n = sum(s["count"] for s in manifest["shards"] if s["split"] == "test")
    assert test_shards and expected_n > 0
    out, sheet = tmp_path / "r.json", tmp_path / "worst.png"
    assert slotnet_main(["evaluate", "--data", str(build), "--json", str(out), "--sheet", str(sheet),
                         "--worst", "4", "--quiet"]) == 0
    entry = json.loads(out.read_text())["datasets"][str(build)]
    assert entry["n"] == expected_n and entry["skipped"]["count"] == 0 and entry["notes"] == []
    n, iou, f1 = _independent_image_diff(test_shards)
    assert n == expected_n
    assert entry["methods"]["image-diff"]["iou"] == pytest.approx(iou, abs=0.1)
    assert entry["methods"]["image-diff"]["f1"] == pytest.approx(f1, abs=0.1)
    # datagen writes objmask and the task: the object-mask row and the per-task table exist.
    assert entry["methods"]["object-mask"]["n"] == expected_n
    assert list(entry["methods"]["image-diff"]["per_task"]) == [TASK]
    assert cv2.imread(str(sheet)).shape[0] == 26 + 22 + min(4, expected_n) * (22 + 256)
