"""`slotnet evaluate` on plain folders and shards: agreement with an independent implementation,
hand-computed cases, skip-and-report of bad samples, JSON/markdown/sheet outputs.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from slotnet.cli import main as slotnet_main
from slotnet.datasets import SkipReport, iter_samples
from tests.helpers.arrays import iou_f1
from tests.helpers.eval_data import make_triplets, write_manifest, write_plain, write_shard

# ------------------------------------------------------------------------------------------- helpers


def reference_means(folder: Path, threshold: int = 50) -> dict[str, Any]:
    """INDEPENDENT implementation (no slotnet import): cv2 reads + numpy, mean over images in %.

    Returns ``{method: {"iou", "f1", "n"}}`` plus ``"_per_image_diff_iou": {key: image-diff IoU}``.

    image-diff: |gray(start) - gray(end)| > threshold on the decoder's gray; object-mask: objmask.
    Per image IoU = |P&G| / |P|G|, F1 = 2|P&G| / (|P| + |G|), both 1 when P and G are empty.
    """
    keys = sorted({name.split(".")[0] for name in os.listdir(folder) if ".start." in name})
    sums = {"image-diff": [0.0, 0.0, 0], "object-mask": [0.0, 0.0, 0]}
    per_image: dict[str, float] = {}

    for key in keys:
        start_file = next(f for f in os.listdir(folder) if f.startswith(key + ".start."))
        end_file = next(f for f in os.listdir(folder) if f.startswith(key + ".end."))
        start = cv2.imread(str(folder / start_file), cv2.IMREAD_GRAYSCALE).astype(np.int32)
        end = cv2.imread(str(folder / end_file), cv2.IMREAD_GRAYSCALE).astype(np.int32)
        gt = cv2.imread(str(folder / f"{key}.mask.png"), cv2.IMREAD_GRAYSCALE) > 127
        iou, f1 = iou_f1(np.abs(start - end) > threshold, gt)
        per_image[key] = iou
        sums["image-diff"][0] += iou
        sums["image-diff"][1] += f1
        sums["image-diff"][2] += 1
        if (folder / f"{key}.objmask.png").exists():
            iou, f1 = iou_f1(cv2.imread(str(folder / f"{key}.objmask.png"), cv2.IMREAD_GRAYSCALE) > 127, gt)
            sums["object-mask"][0] += iou
            sums["object-mask"][1] += f1
            sums["object-mask"][2] += 1
    out: dict[str, Any] = {name: {"iou": 100 * s[0] / s[2], "f1": 100 * s[1] / s[2], "n": s[2]}
                           for name, s in sums.items() if s[2]}
    out["_per_image_diff_iou"] = per_image
    return out


def run_cli(*args: str) -> int:
    return slotnet_main(["evaluate", *args])


# ------------------------------------------------------------------------------------------- tests


def test_plain_folder_matches_independent_implementation(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = write_plain(tmp_path / "frames", make_triplets(14, seed=1))
    out = tmp_path / "r.json"
    assert run_cli("--data", str(folder), "--baselines", "image-diff,object-mask", "--json", str(out)) == 0
    methods = json.loads(out.read_text())["datasets"][str(folder)]["methods"]
    reference = reference_means(folder)
    for name in ("image-diff", "object-mask"):
        assert methods[name]["iou"] == pytest.approx(reference[name]["iou"], abs=0.1)
        assert methods[name]["f1"] == pytest.approx(reference[name]["f1"], abs=0.1)
        assert methods[name]["n"] == 14
    # The data is not degenerate: the two baselines and the two metrics really differ.
    assert abs(methods["image-diff"]["iou"] - methods["object-mask"]["iou"]) > 1.0
    assert 5.0 < methods["image-diff"]["iou"] < methods["image-diff"]["f1"] < 95.0
    table = capsys.readouterr().out
    assert f"| image-diff (> 50) | {methods['image-diff']['f1']:.2f} | {methods['image-diff']['iou']:.2f} |" in table


def test_console_script_threshold_option(tmp_path: Path) -> None:
    folder = write_plain(tmp_path / "frames", make_triplets(6, seed=2), "png")
    out = tmp_path / "r.json"
    exe = Path(sys.executable).with_name("slotnet")
    proc = subprocess.run([str(exe), "evaluate", "--data", str(folder), "--baselines", "image-diff",
                           "--diff-threshold", "20", "--json", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert result["methods"]["image-diff"]["threshold"] == 20
    reference = reference_means(folder, threshold=20)
    assert result["datasets"][str(folder)]["methods"]["image-diff"]["iou"] == pytest.approx(reference["image-diff"]["iou"], abs=0.1)


def _tiny_case(folder: Path) -> Path:
    """Two 4x4 PNG samples computed by hand (see test_hand_computed_tiny_case)."""
    folder.mkdir(parents=True)
    start = np.zeros((4, 4, 3), np.uint8)
    end = start.copy()
    end[0, 0] = end[0, 1] = 200  # diff 200: predicted
    end[3, 3] = 30  # diff 30: below 50, predicted only with --diff-threshold 20
    slot = np.zeros((4, 4), np.uint8)
    slot[0, 0] = slot[1, 0] = slot[1, 1] = 255
    objmask = np.zeros((4, 4), np.uint8)
    objmask[1, 0] = 255
    for key, (s, e, m, o) in {"a": (start, end, slot, objmask),
                              "b": (start, start, np.zeros((4, 4), np.uint8), np.zeros((4, 4), np.uint8))}.items():
        cv2.imwrite(str(folder / f"{key}.start.png"), s)
        cv2.imwrite(str(folder / f"{key}.end.png"), e)
        cv2.imwrite(str(folder / f"{key}.mask.png"), m)
        cv2.imwrite(str(folder / f"{key}.objmask.png"), o)
    return folder


def test_hand_computed_tiny_case(tmp_path: Path) -> None:
    folder = _tiny_case(tmp_path / "tiny")
    out = tmp_path / "r.json"
    assert run_cli("--data", str(folder), "--json", str(out), "--quiet") == 0
    methods = json.loads(out.read_text())["datasets"][str(folder)]["methods"]
    # a: pred {(0,0),(0,1)}, gt {(0,0),(1,0),(1,1)}: IoU 1/4, F1 2/5. b: both empty -> 1.
    assert methods["image-diff"]["iou"] == pytest.approx(62.5)
    assert methods["image-diff"]["f1"] == pytest.approx(70.0)
    assert methods["image-diff"]["precision"] == pytest.approx(75.0)  # (1/2 + 1) / 2
    assert methods["image-diff"]["recall"] == pytest.approx(100 * (1 / 3 + 1) / 2)
    # object-mask a: {(1,0)} vs gt: IoU 1/3, F1 1/2, b: both empty.
    assert methods["object-mask"]["iou"] == pytest.approx(100 * (1 / 3 + 1) / 2)
    assert methods["object-mask"]["f1"] == pytest.approx(75.0)
    assert run_cli("--data", str(folder), "--baselines", "image-diff", "--diff-threshold", "20",
                   "--json", str(out), "--quiet") == 0
    methods = json.loads(out.read_text())["datasets"][str(folder)]["methods"]
    # a: pred now 3 px, 1 shared: IoU 1/5, F1 2/6.
    assert methods["image-diff"]["iou"] == pytest.approx(60.0)
    assert methods["image-diff"]["f1"] == pytest.approx(100 * (1 / 3 + 1) / 2)


def test_json_shape_and_data_key_as_given(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_plain(tmp_path / "frames", make_triplets(4, seed=3))
    write_shard(tmp_path / "shards" / "test-000000.tar", make_triplets(3, seed=4))
    monkeypatch.chdir(tmp_path)
    assert run_cli("--data", "frames", "--data", "shards/*.tar", "--json", "r.json", "--quiet") == 0
    result = json.loads((tmp_path / "r.json").read_text())
    assert list(result["datasets"]) == ["frames", "shards/*.tar"]
    assert result["datasets"]["frames"]["n"] == 4 and result["datasets"]["shards/*.tar"]["n"] == 3
    for entry in result["datasets"].values():
        assert set(entry["methods"]) == {"image-diff", "object-mask"}
        for scores in entry["methods"].values():
            assert {"iou", "f1", "precision", "recall", "n", "per_task"} <= set(scores)
            assert 0.0 <= scores["iou"] <= scores["f1"] <= 100.0
            assert set(scores["per_task"]) == {"egg", "cup"}
    assert result["methods"]["image-diff"]["kind"] == "baseline"
    assert any("object-box" in note for note in result["notes"])  # not run without --sam, and said so


def test_object_mask_skipped_with_note_without_objmask(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = write_plain(tmp_path / "frames", make_triplets(3, seed=5, objmask=False))
    out = tmp_path / "r.json"
    assert run_cli("--data", str(folder), "--baselines", "image-diff,object-mask", "--json", str(out)) == 0
    entry = json.loads(out.read_text())["datasets"][str(folder)]
    assert list(entry["methods"]) == ["image-diff"]
    assert "object-mask: skipped, the data has no objmask" in entry["notes"]
    printed = capsys.readouterr().out
    assert "| object-mask | - | - |" in printed
    assert "object-mask: skipped, the data has no objmask" in printed


def test_bad_samples_are_skipped_counted_and_named(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = write_plain(tmp_path / "frames", make_triplets(6, seed=6), "png")
    (folder / "case_001.start.png").write_bytes(b"\xff\xd8 not an image")  # corrupt image
    cv2.imwrite(str(folder / "case_002.mask.png"), np.zeros((5, 5), np.uint8))  # mis-sized mask
    (folder / "case_003.mask.png").unlink()  # missing field
    (folder / "results.json").write_text("{}")  # a lone json is not a sample: not reported
    out = tmp_path / "r.json"
    assert run_cli("--data", str(folder), "--json", str(out)) == 0
    entry = json.loads(out.read_text())["datasets"][str(folder)]
    assert entry["n"] == 3
    assert entry["skipped"]["count"] == 3
    messages = entry["skipped"]["samples"]
    assert any("case_001.start.png" in m and "not a decodable image" in m for m in messages)
    assert any("case_002.mask.png" in m and "5x5" in m for m in messages)
    assert any("case_003.mask.png" in m and "missing" in m for m in messages)
    err = capsys.readouterr().err
    assert "warning: skipped" in err and "case_001.start.png" in err
    # The remaining samples are scored exactly as without the bad ones.
    for key in ("case_001", "case_002", "case_003"):
        for path in folder.glob(f"{key}.*"):
            path.unlink()
    assert entry["methods"]["image-diff"]["iou"] == pytest.approx(reference_means(folder)["image-diff"]["iou"], abs=1e-9)


@pytest.mark.parametrize("cut_inside_member", [True, False])
def test_truncated_shard_and_manifest_split(tmp_path: Path, cut_inside_member: bool) -> None:
    out_dir = tmp_path / "build"
    test_a = make_triplets(5, seed=7)
    test_b = make_triplets(4, seed=8)
    for t in test_b:
        t["key"] = t["key"].replace("case", "other")
    train = make_triplets(2, seed=9)
    write_shard(out_dir / "test-000000.tar", test_a)
    shard_b = write_shard(out_dir / "test-000001.tar", test_b)
    write_shard(out_dir / "train-000000.tar", train)
    write_manifest(out_dir, [("train-000000.tar", "train", 2), ("test-000000.tar", "test", 5), ("test-000001.tar", "test", 4)])
    # Cut shard b inside the first member of its third sample, or exactly before that member's
    # header (tarfile then stops silently; the missing end-of-archive blocks give it away).
    import tarfile

    with tarfile.open(shard_b) as tar:
        third = next(m for m in tar.getmembers() if m.name.startswith("other_002."))
    shard_b.write_bytes(shard_b.read_bytes()[: third.offset_data + 300 if cut_inside_member else third.offset])
    complete = 2 if cut_inside_member else 1  # at a header cut, the last sample may be incomplete: dropped
    out = tmp_path / "r.json"
    assert run_cli("--data", str(out_dir), "--json", str(out), "--quiet") == 0
    entry = json.loads(out.read_text())["datasets"][str(out_dir)]
    assert entry["n"] == 5 + complete
    assert entry["skipped"]["count"] == 1
    (message,) = entry["skipped"]["samples"]
    assert "test-000001.tar" in message and "truncated" in message and f"after {complete} samples" in message
    assert f"other_00{complete}" in message
    assert any(f"the manifest lists 9 test samples; {5 + complete} were evaluated" in note for note in entry["notes"])
    assert run_cli("--data", str(out_dir), "--split", "train", "--json", str(out), "--quiet") == 0
    assert json.loads(out.read_text())["datasets"][str(out_dir)]["n"] == 2


def test_markdown_worst_list_and_sheet(tmp_path: Path) -> None:
    folder = write_plain(tmp_path / "frames", make_triplets(8, seed=10), "png")
    out, md, sheet = tmp_path / "r.json", tmp_path / "r.md", tmp_path / "worst.png"
    assert run_cli("--data", str(folder), "--json", str(out), "--markdown", str(md),
                   "--worst", "3", "--sheet", str(sheet), "--quiet") == 0
    result = json.loads(out.read_text())
    worst = result["worst"]
    assert worst["method"] == "image-diff"  # no Slot-Net: the first baseline
    per_image = reference_means(folder)["_per_image_diff_iou"]
    expected = sorted(per_image, key=lambda k: (per_image[k], k))[:3]
    assert [c["key"] for c in worst["cases"]] == expected
    assert [c["iou"] for c in worst["cases"]] == pytest.approx([100 * per_image[k] for k in expected])
    image = cv2.imread(str(sheet))
    assert image.shape == (26 + 22 + 3 * (22 + 256), 4 * 256, 3)
    # Gray decode was enough for image-diff, yet the start column shows the start in colour
    # (decoded from the kept bytes): its channels differ, the diff column's do not.
    top = 26 + 22 + 22
    start_cell = image[top:top + 256, 0:256].reshape(-1, 3).astype(float).mean(0)
    diff_cell = image[top:top + 256, 256:512].reshape(-1, 3).astype(float)
    assert np.ptp(start_cell) > 3.0
    assert np.array_equal(diff_cell[:, 0], diff_cell[:, 1]) and np.array_equal(diff_cell[:, 1], diff_cell[:, 2])
    text = md.read_text()
    entry = result["datasets"][str(folder)]["methods"]["object-mask"]
    assert f"| object-mask | {entry['f1']:.2f} | {entry['iou']:.2f} |" in text
    assert "Per task:" in text and "| egg | 4 |" in text


def test_reader_gray_and_colour_modes_agree_with_cv2(tmp_path: Path) -> None:
    triplets = make_triplets(5, seed=11)
    shard = write_shard(tmp_path / "s.tar", triplets)
    colour = list(iter_samples(str(shard), color=True, gray=True, workers=2))
    gray = list(iter_samples(str(shard), color=False, gray=True, workers=0))
    assert [s.key for s in colour] == [s.key for s in gray] == [t["key"] for t in triplets]
    for c, g, t in zip(colour, gray, triplets, strict=True):
        assert g.start is None and c.start is not None and c.start.shape == t["start"].shape
        reference = cv2.imdecode(np.frombuffer(c.start_bytes, np.uint8), cv2.IMREAD_GRAYSCALE)
        assert np.array_equal(g.start_gray, reference) and np.array_equal(c.start_gray, reference)
        assert np.array_equal(g.slot_mask, t["slot"]) and np.array_equal(g.object_mask, t["obj"])
        assert g.task == t["meta"]["task"]


def test_brace_and_text_shard_lists_and_a_corrupt_shard(tmp_path: Path) -> None:
    write_shard(tmp_path / "s-0.tar", make_triplets(2, seed=12))
    write_shard(tmp_path / "s-1.tar", make_triplets(3, seed=13))
    report = SkipReport()
    samples = list(iter_samples(str(tmp_path / "s-{0..1}.tar"), report=report))
    assert len(samples) == 5 and report.count == 0
    (tmp_path / "shards.txt").write_text("# test shards\ns-1.tar\n" + str(tmp_path / "s-0.tar") + "\n")
    assert [s.key for s in iter_samples(str(tmp_path / "shards.txt"))] == [f"case_{i:03d}" for i in (0, 1, 2, 0, 1)]
    (tmp_path / "s-1.tar").write_bytes(b"garbage" * 100)
    samples = list(iter_samples(str(tmp_path / "s-{0..1}.tar"), report=report))
    assert len(samples) == 2 and report.count == 1 and "s-1.tar" in report.messages[0]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--data", "nowhere/*.tar"], "matches no shard"),
        (["--baselines", "image-diff,magic"], "unknown baseline 'magic'"),
        (["--baselines", "object-box"], "object-box needs --sam"),
        (["--checkpoint", "no_such_ckpt"], "--checkpoint no_such_ckpt"),
        (["--json", "frames/case_000.json/r.json"], "--json frames/case_000.json/r.json: frames/case_000.json is a file"),
    ],
)
def test_user_errors_exit_2_with_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture, args: list[str], message: str) -> None:
    write_plain(tmp_path / "frames", make_triplets(1, seed=14))
    monkeypatch.chdir(tmp_path)
    full = args if "--data" in args else ["--data", "frames", *args]
    assert run_cli(*full) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err


def test_iter_samples_gives_rgb_samples_of_plain_png_files(tmp_path: Path) -> None:
    from slotnet.datasets import iter_samples

    triplets = make_triplets(3, seed=15)
    folder = write_plain(tmp_path / "frames", triplets, "png")
    decoded = list(iter_samples(str(folder), workers=0))
    assert [t.key for t in decoded] == [t["key"] for t in triplets]
    for got, want in zip(decoded, triplets, strict=True):
        assert np.array_equal(got.start, want["start"]) and np.array_equal(got.end, want["end"])  # PNG: lossless RGB
        assert np.array_equal(got.slot_mask, want["slot"]) and got.meta["task"] == want["meta"]["task"]


def test_evaluate_api_rejects_a_dataset_given_twice(tmp_path: Path) -> None:
    from slotnet.errors import UserError
    from slotnet.evaluate import evaluate

    folder = write_plain(tmp_path / "frames", make_triplets(1, seed=16))
    with pytest.raises(UserError, match="given twice"):
        evaluate([str(folder), str(folder)])


def test_outputs_into_missing_folders_are_created(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_plain(tmp_path / "frames", make_triplets(2, seed=17))
    monkeypatch.chdir(tmp_path)
    assert run_cli("--data", "frames", "--json", "new/deep/r.json", "--markdown", "new/r.md", "--sheet", "new/s/sheet.png",
                   "--quiet") == 0
    assert json.loads((tmp_path / "new/deep/r.json").read_text())["datasets"]
    assert (tmp_path / "new/r.md").read_text().startswith("## Slot segmentation") and (tmp_path / "new/s/sheet.png").is_file()
    assert not list((tmp_path / "new").rglob("*.tmp"))  # atomic writes leave no temporaries
