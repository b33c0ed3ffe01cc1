"""The cross-domain dev set (benchmarks/devset): layout, ground truth, styles, determinism, evaluation.

The photographs of the pinned wheels need a download, so these tests give the generator a folder of
small images written here (``--photos``); the wheel reading is tested on a wheel built here.
"""
from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from benchmarks.devset import build as devset_build
from benchmarks.devset.assets import PhotoLibrary, WheelSource, extract_members
from benchmarks.devset.compose import DevsetConfig, generate_sample
from benchmarks.devset.report import report
from slotnet.errors import UserError
from slotnet.evaluate import evaluate

SIZE = 96


@pytest.fixture(scope="module")
def photos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three small "photographs": smooth colour fields with fine grain and a few sharp shapes."""
    folder = tmp_path_factory.mktemp("photos")
    rng = np.random.default_rng(0)
    for i in range(3):
        low = cv2.resize(rng.uniform(0, 255, (6, 6, 3)).astype(np.float32), (160, 160), interpolation=cv2.INTER_CUBIC)
        image = np.clip(low + rng.normal(0, 12, low.shape), 0, 255).astype(np.uint8)
        cv2.rectangle(image, (20 + 10 * i, 30), (90, 110 - 5 * i), (255, 255 - 60 * i, 40 * i), -1)
        cv2.imwrite(str(folder / f"photo{i}.png"), image)
    return folder


@pytest.fixture(scope="module")
def built(photos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("devset")
    devset_build.build(out, n=4, seed=7, size=SIZE, photos=photos, quiet=True)
    return out


def _read(folder: Path, key: str) -> dict:
    gray = {name: cv2.imread(str(folder / f"{key}.{name}.jpg"), cv2.IMREAD_GRAYSCALE).astype(np.int16) for name in ("start", "end")}
    return {
        **gray,
        "slot": cv2.imread(str(folder / f"{key}.mask.png"), cv2.IMREAD_GRAYSCALE) > 127,
        "object": cv2.imread(str(folder / f"{key}.objmask.png"), cv2.IMREAD_GRAYSCALE) > 127,
        "meta": json.loads((folder / f"{key}.json").read_text()),
    }


def test_layout_masks_and_styles(built: Path) -> None:
    keys = sorted(p.name[: -len(".json")] for p in built.glob("devset_*.json"))
    assert keys == ["devset_0000_removal", "devset_0001_video", "devset_0002_removal", "devset_0003_video"]
    for key in keys:
        sample = _read(built, key)
        meta = sample["meta"]
        assert meta["task"] == f"devset_{meta['style']}" and key.endswith(meta["style"])
        assert sample["start"].shape == (SIZE, SIZE)
        slot, obj = sample["slot"], sample["object"]
        assert slot.sum() > 10 and obj.sum() > 10
        # the object sits in its slot: most of it overlaps the slot opening
        assert (slot & obj).sum() > 0.5 * obj.sum()
        diff = np.abs(sample["start"] - sample["end"])
        if meta["style"] == "removal":  # only the slot changes (the video style is checked below)
            assert diff[obj].mean() > diff[~slot].mean() + 3, key
        else:
            assert diff[obj].mean() > 3, key
    info = json.loads((built / "devset.json").read_text())
    assert info["count"] == 4 and info["styles"] == {"removal": 2, "video": 2}


def test_video_style_has_the_object_elsewhere_in_start(photos: Path) -> None:
    library = PhotoLibrary.from_folder(photos)
    cfg = DevsetConfig(size=SIZE)
    video = generate_sample(library, "video", 11, cfg)
    removal = generate_sample(library, "removal", 11, cfg)
    assert not removal.start_object_mask.any()
    seen = video.start_object_mask
    assert seen.sum() > 10
    # in start the object is mostly outside the slot it fills in end, and the frames differ there
    assert (seen & video.slot_mask).sum() < 0.5 * seen.sum()
    elsewhere = seen & ~video.slot_mask
    diff = np.abs(video.start.astype(np.int16) - video.end.astype(np.int16)).mean(axis=2)
    assert diff[elsewhere].mean() > diff[~(seen | video.slot_mask | video.object_mask)].mean() + 3
    assert video.meta["start_location"] != "absent" and removal.meta["start_location"] == "absent"


def test_same_seed_same_bytes(built: Path, photos: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    devset_build.build(again, n=4, seed=7, size=SIZE, photos=photos, quiet=True)
    files = sorted(p.name for p in built.iterdir())
    assert files == sorted(p.name for p in again.iterdir())
    for name in files:
        assert (built / name).read_bytes() == (again / name).read_bytes(), name
    other = tmp_path / "other"
    devset_build.build(other, n=1, seed=8, size=SIZE, photos=photos, quiet=True)
    assert (other / "devset_0000_removal.start.jpg").read_bytes() != (built / "devset_0000_removal.start.jpg").read_bytes()
    with pytest.raises(UserError, match="other settings"):
        devset_build.build(again, n=4, seed=8, size=SIZE, photos=photos, quiet=True)


def test_evaluate_and_report_per_style(built: Path) -> None:
    result = evaluate([str(built)], baselines=["image-diff", "object-mask"], workers=0)
    entry = result["datasets"][str(built)]
    assert entry["n"] == 4 and entry["skipped"]["count"] == 0
    per_task = entry["methods"]["object-mask"]["per_task"]
    assert set(per_task) == {"devset_removal", "devset_video"}
    # object-mask IoU by hand for the removal samples
    ious = []
    for key in ("devset_0000_removal", "devset_0002_removal"):
        s = _read(built, key)
        ious.append((s["slot"] & s["object"]).sum() / (s["slot"] | s["object"]).sum())
    assert per_task["devset_removal"]["iou"] == pytest.approx(100 * np.mean(ious), abs=1e-6)
    text, payload = report(str(built), [])
    assert payload["counts"] == {"removal": 2, "video": 2, "all": 4}
    assert payload["iou"]["object-mask"]["removal"] == pytest.approx(100 * np.mean(ious), abs=1e-6)
    assert "| image-diff (> 50)" not in text and "| image-diff |" in text and "removal (n=2)" in text


def test_wheel_members_are_checked(tmp_path: Path) -> None:
    data = cv2.imencode(".png", np.full((8, 8, 3), 200, np.uint8))[1].tobytes()
    wheel = tmp_path / "pkg-1.0-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as archive:
        archive.writestr("pkg/data/tex.png", data)
    good = WheelSource("pkg", "1.0", "pkg/data", "texture", {"tex.png": hashlib.sha256(data).hexdigest()})
    written = extract_members(good, wheel, tmp_path / "photos")
    assert [p.read_bytes() for p in written] == [data]
    bad = WheelSource("pkg", "1.0", "pkg/data", "texture", {"tex.png": "0" * 64})
    with pytest.raises(UserError, match="sha256"):
        extract_members(bad, wheel, tmp_path / "photos2")
    missing = WheelSource("pkg", "1.0", "pkg/data", "texture", {"other.png": "0" * 64})
    with pytest.raises(UserError, match="has no pkg/data/other.png"):
        extract_members(missing, wheel, tmp_path / "photos3")


def test_bad_arguments_are_one_line_errors(photos: Path, tmp_path: Path) -> None:
    assert devset_build.main(["--out", str(tmp_path / "x"), "--n", "0", "--photos", str(photos)]) == 2
    assert devset_build.main(["--out", str(tmp_path / "x"), "--photos", str(tmp_path / "nowhere")]) == 2
