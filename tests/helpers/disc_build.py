"""A tiny build world for pipeline tests: a synthetic source of discs as slots, a flat outpainter, and
the config and build helpers around them. The ``disc_backends`` fixture registers both backends."""
from __future__ import annotations

import json
import sys
import types
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from datagen.outpaint import OUTPAINT
from datagen.pipeline import build
from datagen.sources import SOURCES
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.config import load_config
from slotnet.errors import SampleError
from slotnet.shardio import iter_tar_samples
from tests.helpers.paths import DATAGEN_DEFAULTS

DEFAULTS = DATAGEN_DEFAULTS
TASK = "egg in egg carton"
CROP_H, CROP_W = 60, 84
SLOT_CENTRES = ((20, 30), (42, 30), (64, 30))
SLOT_R, OBJECT_R = 9, 6


def disc(cx: int, cy: int, r: int) -> np.ndarray:
    yy, xx = np.mgrid[:CROP_H, :CROP_W]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


class DiscSource:
    """Object-centric image: a tray (alpha 1) with 3 dark disc slots; slots 0 and 2 hold a bright object.

    Source ids listed in ``FAIL`` raise SampleError (a source that fails to render)."""

    name: ClassVar[str] = "discs"
    priority: ClassVar[int] = 0
    auto: ClassVar[bool] = False
    oracle: ClassVar[bool] = True
    FAIL: ClassVar[set[str]] = set()
    LOADS: ClassVar[list[str]] = []

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "test source"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg

    def source_ids(self, task: str) -> list[str]:
        return [f"{i:04d}" for i in range(self.cfg.num_sources)]

    def load(self, task: str, source_id: str, seed: int) -> ObjectCentricImage:
        DiscSource.LOADS.append(source_id)
        if source_id in self.FAIL:
            raise SampleError(f"source {source_id}: cannot render (test)")
        rng = np.random.default_rng(seed)
        tray = np.array(rng.integers(120, 200, size=3), dtype=np.uint8)
        empty = np.empty((CROP_H, CROP_W, 3), np.uint8)
        empty[:] = tray
        alpha = np.zeros((CROP_H, CROP_W), np.float32)
        alpha[8:52, 6:78] = 1.0
        slot_masks = [disc(x, y, SLOT_R) for x, y in SLOT_CENTRES]
        for m in slot_masks:
            empty[m] = (40, 40, 40)
        filled = (0, 2)
        end = empty.copy()
        object_masks = {}
        for i in filled:
            x, y = SLOT_CENTRES[i]
            object_masks[i] = disc(x, y, OBJECT_R)
            end[object_masks[i]] = (250, 240, 200)
        slots = []
        for i in filled:
            start = end.copy()
            start[object_masks[i]] = empty[object_masks[i]]
            slots.append(SlotAnnotation(i, slot_masks[i], object_masks[i], start, "egg"))
        return ObjectCentricImage(source_id, task, end, alpha, slots, {"tray": tray.tolist()})


class FlatOutpaint:
    """Background = a seeded vertical gradient (deterministic, cheap)."""

    name: ClassVar[str] = "flat"
    priority: ClassVar[int] = 0
    auto: ClassVar[bool] = False

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "test outpainter"

    def __init__(self, cfg: Any) -> None:
        pass

    def outpaint(self, canvas_end: np.ndarray, canvas_alpha: np.ndarray, prompt: dict, seed: int) -> tuple[np.ndarray, dict]:
        rng = np.random.default_rng(seed)
        size = canvas_end.shape[0]
        top, bottom = rng.integers(0, 256, size=(2, 3))
        ramp = np.linspace(0.0, 1.0, size)[:, None, None]
        bg = (top * (1 - ramp) + bottom * ramp).astype(np.uint8)
        return np.ascontiguousarray(np.broadcast_to(bg, (size, size, 3))), {"backend": "flat", "model": None}

    BATCHES: ClassVar[list[int]] = []

    def outpaint_batch(self, units: list) -> list[tuple[np.ndarray, dict]]:
        FlatOutpaint.BATCHES.append(len(units))
        return [self.outpaint(*unit) for unit in units]


def register_backend(monkeypatch: pytest.MonkeyPatch, registry: Any, name: str, backend: type) -> None:
    """Make ``backend`` the registry entry ``name`` for one test, through a module of its own."""
    module_name = f"datagen_test_{name}"
    module = types.ModuleType(module_name)
    module.__dict__["BACKEND"] = backend
    monkeypatch.setitem(sys.modules, module_name, module)
    monkeypatch.setitem(registry.modules, name, module_name)


@pytest.fixture
def disc_backends(monkeypatch: pytest.MonkeyPatch) -> None:
    """The disc source and the flat outpainter registered, one process (no RANK), a clean record."""
    register_backend(monkeypatch, SOURCES, "discs", DiscSource)
    register_backend(monkeypatch, OUTPAINT, "flat", FlatOutpaint)
    monkeypatch.delenv("RANK", raising=False)
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    DiscSource.FAIL = set()
    DiscSource.LOADS = []


# removal style, no scene light, clutter or camera effects: START equals END outside the change;
# and a placement scale that keeps the discs several px wide on a 96 px canvas
PLAIN = ("canvas.scale=[0.3,0.6]", "canvas.video_fraction=0", "canvas.photometric_jitter=false", "canvas.light_gradient=0",
         "canvas.shadow_prob=0", "canvas.glare_prob=0", "canvas.defocus_prob=0", "canvas.motion_blur_prob=0",
         "canvas.clutter_copies=[0,0]", "canvas.clutter_placements=[0,0]")


def make_cfg(*extra: str):
    return load_config(DEFAULTS, None, [
        "source.backend=discs", "outpaint.backend=flat", "canvas.size=96", "num_sources=5", "per_slot=2",
        "shards.max_samples=6", "splits.val=0.2", "splits.test=0.2", *PLAIN, *extra,
    ])


def run_build(out: Path, *extra: str, **kw: Any):
    return build(make_cfg(*extra), [TASK], out, log=lambda m: None, progress=False, **kw)


def folder_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}


def samples(out: Path) -> list[dict[str, Any]]:
    """The samples of a build, without ``__url__`` (the shard path), so two folders compare equal."""
    manifest = json.loads((out / "manifest.json").read_text())
    return [{k: v for k, v in s.items() if k != "__url__"}
            for shard in manifest["shards"] for s in iter_tar_samples(out / shard["name"])]
