"""source ``coco``: the format, bad annotations (skipped and counted), export-coco -> build round trip."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from datagen.sources.coco import CocoSource, decode_segmentation, encode_rle
from slotnet.config import load_config
from slotnet.errors import SampleError, UserError
from slotnet.imageio import encode_png, read_image
from tests.helpers.paths import DATAGEN_DEFAULTS, EXAMPLE_MANIFESTS

pytestmark = pytest.mark.usefixtures("torch_one_thread")
DEFAULTS = DATAGEN_DEFAULTS
TASK = "mug on coaster"
H, W = 40, 48


def object_mask() -> np.ndarray:
    mask = np.zeros((H, W), bool)
    mask[12:18, 12:18] = True
    return mask


def write_dataset(folder: Path, mutate: Callable[[dict[str, Any]], Any] | None = None) -> Path:
    """Two images of TASK: image 1 (polygon slot + compressed-RLE object), image 2 (uncompressed RLE)."""
    images = folder / "images"
    images.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for name in ("a.png", "b.png"):
        (images / name).write_bytes(encode_png(rng.integers(0, 255, (H, W, 3), dtype=np.uint8)))
    obj = object_mask()
    flat = obj.flatten(order="F").astype(np.uint8)  # COCO uncompressed RLE counts: column-major runs from 0
    changes = np.flatnonzero(np.diff(np.concatenate([[0], flat, [2]])) != 0)
    counts = np.diff(np.concatenate([[0], changes]))[:-1].tolist() if flat[0] == 0 else [0] + np.diff(changes).tolist()
    counts = [int(c) for c in counts] + ([H * W - sum(counts)] if sum(counts) < H * W else [])
    data = {
        "categories": [{"id": 1, "name": TASK}, {"id": 2, "name": "egg in egg carton"}],
        "images": [
            {"id": 1, "file_name": "a.png", "width": W, "height": H,
             "relations": [{"subject_id": 11, "object_id": 10, "predicate": "placed_in"}]},
            {"id": 2, "file_name": "b.png", "width": W, "height": H,
             "relations": [{"subject_id": 21, "object_id": 20, "predicate": "placed_in"}]},
        ],
        "annotations": [
            {"id": 10, "image_id": 1, "category_id": 1, "role": "slot", "segmentation": [[10, 10, 20, 10, 20, 20, 10, 20]]},
            {"id": 11, "image_id": 1, "category_id": 1, "role": "object", "segmentation": encode_rle(obj), "name": "teacup"},
            {"id": 20, "image_id": 2, "category_id": 1, "role": "slot", "segmentation": [[10, 10, 20, 10, 20, 20, 10, 20]]},
            {"id": 21, "image_id": 2, "category_id": 1, "role": "object", "segmentation": {"size": [H, W], "counts": counts}},
        ],
    }
    if mutate is not None:
        mutate(data)
    path = folder / "annotations.json"
    path.write_text(json.dumps(data))
    return path


def make_source(path: Path) -> CocoSource:
    cfg = load_config(DEFAULTS, None, [f"source.coco={path}", f"source.images={path.parent / 'images'}"])
    return CocoSource(cfg)


def test_reads_polygons_and_both_rle_kinds(tmp_path: Path) -> None:
    source = make_source(write_dataset(tmp_path))
    assert source.source_ids(TASK) == ["a_1", "b_2"] and source.source_ids("egg in egg carton") == []
    assert source.source_ids("mug_on_coaster") == ["a_1", "b_2"]  # task spellings match by slug
    image = source.load(TASK, "a_1", seed=0)
    expected_slot = np.zeros((H, W), bool)
    expected_slot[10:20, 10:20] = True  # pycocotools rasterises the 10..20 square to rows/cols 10..19
    np.testing.assert_array_equal(image.slots[0].slot_mask, expected_slot)
    np.testing.assert_array_equal(image.slots[0].object_mask, object_mask())
    assert image.slots[0].object_name == "teacup" and image.slots[0].start_image is None
    assert (image.foreground_alpha == 1.0).all() and image.foreground_alpha.shape == (H, W)
    np.testing.assert_array_equal(image.end_image, read_image(tmp_path / "images" / "a.png"))
    other = source.load(TASK, "b_2", seed=0)
    np.testing.assert_array_equal(other.slots[0].object_mask, object_mask())  # uncompressed counts
    assert other.slots[0].object_name == "mug"  # default: the task's pick object
    assert image.params["slot_annotation_ids"] == [10] and image.params["object_annotation_ids"] == [11]


def _drop(key: str, index: int) -> Callable[[dict[str, Any]], Any]:
    return lambda d: d[key].pop(index)


BAD_CASES = {
    "missing file": (lambda d: d["images"][0].update(file_name="nope.png"), "image 1 .*does not exist"),
    "polygon outside": (lambda d: d["annotations"][0].update(segmentation=[[10, 10, 90, 10, 90, 20]]), "annotation 10: polygon .*outside"),
    "rle wrong size": (lambda d: d["annotations"][1]["segmentation"].update(size=[H + 1, W]), "annotation 11: RLE size"),
    "slot without object": (lambda d: d["images"][0].update(relations=[]), "annotation 10: slot without an object"),
    "unknown role": (lambda d: d["annotations"][0].update(role="tray"), "annotation 10: role must be"),
    "bad predicate": (lambda d: d["images"][0]["relations"][0].update(predicate="on"), r"relations\[0\]: predicate"),
    "swapped relation": (lambda d: d["images"][0]["relations"][0].update(subject_id=10, object_id=11), "subject_id 10 is not an object"),
    "size mismatch": (lambda d: d["images"][0].update(width=W + 2), "the file is 48x40, the json says 50x40"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_annotation_is_a_sample_error_naming_ids(tmp_path: Path, case: str) -> None:
    mutate, message = BAD_CASES[case]
    source = make_source(write_dataset(tmp_path, mutate))
    first = next(sid for sid in source.source_ids(TASK) if sid.endswith("_1"))  # the id follows the file name
    with pytest.raises(SampleError, match=message):
        source.load(TASK, first, seed=0)
    assert source.load(TASK, "b_2", seed=0).slots  # the other image is fine


def test_bad_file_is_a_user_error(tmp_path: Path) -> None:
    path = write_dataset(tmp_path, lambda d: d.pop("annotations"))
    with pytest.raises(UserError, match="field 'annotations' must be a list"):
        make_source(path)
    assert CocoSource.available(load_config(DEFAULTS, None, []), {}) == (False, "source.coco is not set (--source coco:FILE)")
    with pytest.raises(SampleError, match="the mask is empty"):
        decode_segmentation({"segmentation": encode_rle(np.zeros((4, 4), bool))}, 4, 4, "x")


def test_build_skips_and_counts_bad_images(tmp_path: Path) -> None:
    from datagen.cli import main

    def break_second(d: dict) -> None:
        d["images"][1]["relations"] = []  # image 2: slot 20 without an object

    path = write_dataset(tmp_path / "coco", break_second)
    out = tmp_path / "build"
    rc = main(["build", "--task", TASK, "--out", str(out), "--source", f"coco:{path}", "--images", str(path.parent / "images"),
               "canvas.size=64", "per_slot=2", "--no-progress"])
    assert rc == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["skipped_count"] == 1 and "annotation 20: slot without an object" in json.dumps(manifest["skipped"])
    assert manifest["triplets"] == 2  # image 1: one slot x per_slot 2


def test_export_coco_round_trip(tmp_path: Path) -> None:
    from datagen.cli import main
    from datagen.pipeline import source_seed
    from datagen.sources.procedural import BACKEND as Procedural

    out = tmp_path / "export"
    assert main(["export-coco", "--task", TASK, "--out", str(out), "num_sources=2", "seed=3", "source.size=96"]) == 0
    assert main(["export-coco", "--task", TASK, "--out", str(out)]) == 2  # exists: needs --overwrite
    data = json.loads((out / "annotations.json").read_text())
    roles = sorted({a["role"] for a in data["annotations"]})
    assert roles == ["foreground", "object", "slot"] and len(data["images"]) == 2
    cfg = load_config(DEFAULTS, None, ["num_sources=2", "seed=3", "source.size=96",
                                       f"source.coco={out / 'annotations.json'}", f"source.images={out / 'images'}"])
    coco, procedural = CocoSource(cfg), Procedural(cfg)
    proc_ids = sorted(procedural.source_ids(TASK))[:2]
    assert len(coco.source_ids(TASK)) == 2
    for coco_id, proc_id in zip(coco.source_ids(TASK), proc_ids, strict=True):
        mine, theirs = coco.load(TASK, coco_id, 0), procedural.load(TASK, proc_id, source_seed(cfg, TASK, proc_id))
        np.testing.assert_array_equal(mine.end_image, theirs.end_image)  # PNG: lossless
        assert len(mine.slots) == len(theirs.slots)
        for a, b in zip(mine.slots, theirs.slots, strict=True):
            np.testing.assert_array_equal(a.slot_mask, b.slot_mask)
            np.testing.assert_array_equal(a.object_mask, b.object_mask)
        np.testing.assert_array_equal(mine.foreground_alpha > 0.5, (theirs.foreground_alpha > 0.5) | np.logical_or.reduce(
            [s.slot_mask | s.object_mask for s in theirs.slots]))
    build = tmp_path / "build"
    rc = main(["build", "--task", TASK, "--out", str(build), "--source", f"coco:{out / 'annotations.json'}",
               "--images", str(out / "images"), "canvas.size=64", "per_slot=1", "--no-progress"])
    assert rc == 0
    manifest = json.loads((build / "manifest.json").read_text())
    assert manifest["skipped_count"] == 0 and manifest["triplets"] == sum(len(i["relations"]) for i in data["images"])


def test_example_manifest_loads() -> None:
    folder = EXAMPLE_MANIFESTS
    path = folder / "coco_mug_on_coaster.json"
    # The example ships with the repository (README): a missing one is a failure, not a skip.
    assert path.is_file(), f"{path}: the shipped COCO example is missing"
    assert (folder / "images").is_dir(), f"{folder / 'images'}: the example's images are missing"
    cfg = load_config(DEFAULTS, None, [f"source.coco={path}", f"source.images={folder / 'images'}"])
    source = CocoSource(cfg)
    ids = source.source_ids(TASK)
    assert ids
    kinds = set()
    for sid in ids:
        image = source.load(TASK, sid, 0)
        assert image.slots and all(s.object_mask.any() and s.slot_mask.any() for s in image.slots)
    for ann in json.loads(path.read_text())["annotations"]:
        kinds.add("polygon" if isinstance(ann["segmentation"], list) else "rle")
    assert kinds == {"polygon", "rle"}
