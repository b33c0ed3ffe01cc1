"""datagen.sources.scene3d: start/end frame pairs from the 3-D renderer, through the datagen pipeline."""
from __future__ import annotations

import json
import tarfile
from pathlib import Path

import numpy as np
import pytest

from datagen.sources import SOURCES
from slotnet.config import load_config
from slotnet.errors import SampleError

ROOT = Path(__file__).resolve().parents[2]
DEFAULTS = ROOT / "datagen" / "defaults.yaml"
TASK = "egg in egg carton"


def source(size: int = 160) -> object:
    cfg = load_config(DEFAULTS, None, ["source.backend=scene3d", f"source.size={size}", "num_sources=3"])
    return SOURCES.create("scene3d", cfg)


def test_a_pair_has_the_slot_empty_in_start_and_filled_in_end() -> None:
    src = source()
    ids = src.source_ids(TASK)
    assert ids == sorted(ids) and len(ids) == 3 and all("." not in i for i in ids)
    image = src.load(TASK, ids[1], seed=7)
    assert image.end_image.shape == (160, 160, 3) and image.end_image.dtype == np.uint8
    assert (image.foreground_alpha == 1).all() and len(image.slots) == 1
    slot = image.slots[0]
    assert slot.start_image is not None and slot.start_image.shape == image.end_image.shape
    # light, camera and sensor noise differ between the frames: no pixel-identical background
    assert (slot.start_image != image.end_image).any(axis=2).mean() > 0.5
    # the object sits in the slot: its END mask covers most of the START slot (the camera moved a little)
    overlap = (slot.slot_mask & slot.object_mask).sum() / slot.slot_mask.sum()
    assert slot.slot_mask.sum() >= 20 and overlap > 0.4
    again = src.load(TASK, ids[1], seed=7)
    assert np.array_equal(again.end_image, image.end_image) and np.array_equal(again.slots[0].start_image, slot.start_image)
    assert image.params["tray"]["kind"] == "cavity"
    assert source().load("cup on coaster", source().source_ids("cup on coaster")[0], seed=3).params["tray"]["kind"] == "seats"


def test_a_foreign_source_id_is_a_sample_error() -> None:
    with pytest.raises(SampleError, match="not a scene3d source"):
        source().load(TASK, "egg_in_egg_carton_0001", seed=0)


def test_auto_keeps_the_procedural_source_and_scene3d_is_named() -> None:
    cfg = load_config(DEFAULTS, None, [])
    assert SOURCES.resolve("auto", cfg, {})[0] == "procedural"
    assert SOURCES.resolve("scene3d", cfg, {})[0] == "scene3d"


def test_build_with_the_scene3d_config_writes_frame_sized_triplets(tmp_path: Path) -> None:
    from datagen.cli import main

    out = tmp_path / "d"
    code = main(["build", "--task", TASK, "--config", str(ROOT / "configs" / "datagen_scene3d.yaml"), "--out", str(out),
                 "num_sources=2", "source.size=128", "canvas.size=128"])
    assert code == 0
    shards = sorted(out.glob("*.tar"))
    assert shards
    with tarfile.open(shards[0]) as tar:
        names = tar.getnames()
        meta = json.loads(tar.extractfile(next(n for n in names if n.endswith(".json"))).read())
    assert any(n.endswith(".start.jpg") for n in names) and any(n.endswith(".mask.png") for n in names)
    assert meta["source_params"]["renderer"] == "scene3d" and meta["style"] == "removal"
    assert meta["transform"]["scale"] == 1.0 and meta["transform"]["rotation_deg"] == 0.0
