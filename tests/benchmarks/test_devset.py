"""The cross-domain dev set (benchmarks/devset): layout, ground truth, styles, hard cases, determinism,
the first generator kept as it was, the photographs' sources, and the report against hand-computed IoUs.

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
from benchmarks.devset.assets import SOURCES, SOURCES_V2, PhotoLibrary, WheelSource, extract_members, shaded_relief
from benchmarks.devset.compose import DevsetConfig, generate_sample
from benchmarks.devset.hardcases import HARD_CASES, all_kinds, shadow_field
from benchmarks.devset.report import report
from slotnet.errors import UserError
from slotnet.evaluate import evaluate
from slotnet.imageio import encode_mask_png, encode_png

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
    """Generator 1 (the first dev set), 4 samples."""
    out = tmp_path_factory.mktemp("devset")
    devset_build.build(out, n=4, seed=7, size=SIZE, photos=photos, quiet=True, generator=1)
    return out


@pytest.fixture(scope="module")
def built_hard(photos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Generator 2, 14 samples: every hard-case kind of both styles."""
    out = tmp_path_factory.mktemp("devset_hard")
    devset_build.build(out, n=14, seed=7, size=SIZE, photos=photos, quiet=True)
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


def test_generator_1_is_the_first_dev_set(built: Path) -> None:
    """The first dev set's draws for seed 7 (placement, object, start place, camera tilt, JPEG), as it wrote them."""
    expected = {"devset_0000_removal": ("round_wells", "blob", "absent", 12.202, 71, ["empty", "copy", "copy"]),
                "devset_0001_video": ("holder", "matched", "tray_top", 0.556, 89, []),
                "devset_0002_removal": ("holder", "matched", "absent", 17.212, 94, []),
                "devset_0003_video": ("round_wells", "poly", "tray_top", 9.584, 70, ["empty", "copy"] * 3 + ["empty"])}
    for key, want in expected.items():
        m = _read(built, key)["meta"]
        got = (m["placement"], m["object_family"], m["start_location"], m["camera"]["tilt_deg"],
               m["shots"]["end"]["jpeg_quality"], m["other_slots"])
        assert got == want, key
        assert m["task"] == f"devset_{m['style']}" and "hard_case" not in m
    identity = json.loads((built / "devset.json").read_text())["identity"]
    assert identity["generator_version"] == 1 and "hard_cases" not in identity


def test_every_hard_case_appears(built_hard: Path) -> None:
    metas = [json.loads(p.read_text()) for p in sorted(built_hard.glob("devset_*.json"))]
    assert {m["hard_case"] for m in metas} == set(all_kinds())
    for style, kinds in HARD_CASES.items():
        assert {m["hard_case"] for m in metas if m["style"] == style} == set(kinds)
    hard = json.loads((built_hard / "devset.json").read_text())["identity"]["hard_cases"]
    for m in metas:
        case = m["hard_case"]
        assert m["task"] == f"devset_{m['style']}_{case}"
        if case in ("beside_tray", "on_tray"):
            assert m["start_location"] == case, m["key"]
        if case == "other_slot":
            assert m["start_location"].startswith("slot") and m["placement"] in ("grid_tray", "round_wells")
        if case == "low_contrast":
            assert m["matched_material"]
        if case == "low_contrast" and m["style"] == "video":  # it starts on a table of its own material
            assert m["table_photo"] == m["object_photo"]
        if case == "perspective":
            assert hard["perspective_tilt"][0] <= m["camera"]["tilt_deg"] <= hard["perspective_tilt"][1]
        if case == "camera":
            assert all(hard["camera_jpeg"][0] <= m["shots"][f]["jpeg_quality"] <= hard["camera_jpeg"][1] for f in ("start", "end"))
        assert (m["shadow"] is not None) == (case == "shadow")


def test_shadow_darkens_one_frame_only(built_hard: Path) -> None:
    key = next(p.name[:-5] for p in sorted(built_hard.glob("devset_*.json")) if json.loads(p.read_text())["hard_case"] == "shadow")
    sample = _read(built_hard, key)
    shaded, clear = ("start", "end") if sample["meta"]["shadow"]["frame"] == "start" else ("end", "start")
    outside = ~(sample["slot"] | sample["object"])
    # away from the slot the frames differ by one gain, except where the shadow falls: there much darker
    ratio = (sample[shaded][outside] + 1.0) / (sample[clear][outside] + 1.0)
    assert np.percentile(ratio, 2) < 0.85 * np.median(ratio)
    light, info = shadow_field(np.random.default_rng(0), 64)
    assert light.max() <= 1.0 and 1 - info["strength"] - 1e-6 <= light.min() < 1 - 0.4 * info["strength"]


def test_photographs_come_from_the_listed_wheels_only() -> None:
    """The dev set reads only these packages' files: the photographs kept for held-out checks are not among them."""
    assert [s.package for s in SOURCES] == ["robosuite", "scipy", "imgaug", "matplotlib", "mahotas", "pywavelets"]
    assert {s.package for s in SOURCES_V2} == {"robosuite", "scipy", "imgaug", "matplotlib", "mahotas", "pywavelets", "ultralytics"}
    assert SOURCES_V2[: len(SOURCES)] == SOURCES
    for source in SOURCES_V2:
        assert source.members and all(len(d) == 64 and set(d) <= set("0123456789abcdef") for d in source.members.values())
    relief = shaded_relief(np.add.outer(np.arange(40.0), np.zeros(30)))
    assert relief.shape == (40, 30, 3) and relief.dtype == np.uint8 and relief[-1].mean() > relief[0].mean()


def test_same_seed_same_bytes(built_hard: Path, photos: Path, tmp_path: Path) -> None:
    built = built_hard
    again = tmp_path / "again"
    devset_build.build(again, n=14, seed=7, size=SIZE, photos=photos, quiet=True)
    files = sorted(p.name for p in built.iterdir())
    assert files == sorted(p.name for p in again.iterdir())
    for name in files:
        assert (built / name).read_bytes() == (again / name).read_bytes(), name
    other = tmp_path / "other"
    devset_build.build(other, n=1, seed=8, size=SIZE, photos=photos, quiet=True)
    assert (other / "devset_0000_removal.start.jpg").read_bytes() != (built / "devset_0000_removal.start.jpg").read_bytes()
    with pytest.raises(UserError, match="other settings"):
        devset_build.build(again, n=4, seed=8, size=SIZE, photos=photos, quiet=True)
    with pytest.raises(UserError, match="other settings"):
        devset_build.build(again, n=4, seed=7, size=SIZE, photos=photos, quiet=True, generator=1)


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


def _square(rows: slice, cols: slice, size: int = 32) -> np.ndarray:
    mask = np.zeros((size, size), bool)
    mask[rows, cols] = True
    return mask


def test_report_per_style_and_hard_case_by_hand(tmp_path: Path) -> None:
    """Four hand-made samples whose object-mask and image-diff IoUs are known exactly."""
    slot = _square(slice(0, 10), slice(0, 10))
    cases = {  # key: (task, objmask, start differs from end exactly on the slot)
        "a": ("devset_removal_camera", _square(slice(0, 10), slice(0, 5)), False),   # object-mask IoU 1/2
        "b": ("devset_video_camera", slot, True),                                   # 1; image-diff 1
        "c": ("devset_video_shadow", _square(slice(0, 10), slice(5, 15)), False),   # 50 / 150 = 1/3
        "d": ("devset_removal_shadow", _square(slice(20, 30), slice(20, 30)), False),  # 0
    }
    for key, (task, objmask, changed) in cases.items():
        start = np.full((32, 32, 3), 100, np.uint8)
        end = start.copy()
        if changed:
            end[slot] = 255
        (tmp_path / f"{key}.start.png").write_bytes(encode_png(start))
        (tmp_path / f"{key}.end.png").write_bytes(encode_png(end))
        (tmp_path / f"{key}.mask.png").write_bytes(encode_mask_png(slot))
        (tmp_path / f"{key}.objmask.png").write_bytes(encode_mask_png(objmask))
        (tmp_path / f"{key}.json").write_text(json.dumps({"task": task}))
    text, payload = report(str(tmp_path), [])
    third = 100 / 3
    want_style = {"object-mask": {"removal": 25.0, "video": (100 + third) / 2, "all": (50 + 100 + third) / 4},
                  "image-diff": {"removal": 0.0, "video": 50.0, "all": 25.0}}
    want_kind = {"object-mask": {"camera": 75.0, "shadow": third / 2, "removal/camera": 50.0, "removal/shadow": 0.0,
                                 "video/camera": 100.0, "video/shadow": third},
                 "image-diff": {"camera": 50.0, "shadow": 0.0, "removal/camera": 0.0, "removal/shadow": 0.0,
                                "video/camera": 100.0, "video/shadow": 0.0}}
    for method in want_style:
        assert payload["iou"][method] == pytest.approx(want_style[method], abs=1e-6)
        assert payload["hard_cases"]["iou"][method] == pytest.approx(want_kind[method], abs=1e-6)
    assert payload["counts"] == {"removal": 2, "video": 2, "all": 4}
    assert payload["hard_cases"]["counts"] == {"camera": 2, "shadow": 2, "removal/camera": 1, "removal/shadow": 1,
                                               "video/camera": 1, "video/shadow": 1}
    assert "per hard case" in text and "| object-mask | 75.0 | 16.7 |" in text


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
