"""Check a build folder: every shard of the manifest exists, has its sha256 and sample count, and
every sample has the five fields (optionally decoded and checked: sizes, binary non-empty masks)."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from datagen.shards import file_sha256
from slotnet.errors import SampleError, UserError
from slotnet.shardio import iter_tar_samples, read_manifest
from slotnet.triplets import SPLITS, decode_triplet

FIELDS = ("start.jpg", "end.jpg", "mask.png", "objmask.png", "json")


@dataclass
class InspectReport:
    shards: int = 0
    triplets: int = 0
    per_split: dict[str, int] = field(default_factory=lambda: {s: 0 for s in SPLITS})
    per_task: dict[str, int] = field(default_factory=dict)
    skipped: int = 0


def inspect_build(folder: str | Path, decode: bool = False) -> InspectReport:
    """Raise :class:`UserError` (one line naming the shard) on the first problem."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    report = InspectReport(skipped=int(manifest.get("skipped_count", 0)))
    for entry in manifest["shards"]:
        name = entry.get("name")
        path = folder / str(name)
        if not path.is_file():
            raise UserError(f"{path}: shard listed in manifest.json is missing")
        size = path.stat().st_size
        if "bytes" in entry and size != entry["bytes"]:
            raise UserError(f"{path}: truncated or changed shard ({size} bytes, manifest says {entry['bytes']})")
        if file_sha256(path) != entry.get("sha256"):
            raise UserError(f"{path}: sha256 differs from manifest.json (corrupt or changed shard)")
        count = 0
        for sample in iter_tar_samples(path):  # ShardReadError (a UserError) naming the shard if it is damaged
            missing = [f for f in FIELDS if f not in sample]
            if missing:
                raise UserError(f"{path}: sample {sample['__key__']} lacks field(s) {', '.join(missing)}")
            if decode:
                _check_sample(path, sample)
            task = _task_of(sample)
            report.per_task[task] = report.per_task.get(task, 0) + 1
            count += 1
        if count != entry.get("count"):
            raise UserError(f"{path}: {count} samples, manifest.json says {entry.get('count')}")
        report.shards += 1
        report.triplets += count
        split = str(entry.get("split"))
        report.per_split[split] = report.per_split.get(split, 0) + count
    return report


def _task_of(sample: dict[str, Any]) -> str:
    try:
        return str(json.loads(sample["json"]).get("task", "?"))
    except ValueError:
        return "?"


def _check_sample(path: Path, sample: dict[str, Any]) -> None:
    try:
        trip = decode_triplet(sample, origin=str(path))
    except SampleError as err:
        raise UserError(str(err)) from None
    if not trip.slot_mask.any():
        raise UserError(f"{path}: sample {trip.key} has an empty slot mask")
    for name in ("mask.png", "objmask.png"):
        raw = cv2.imdecode(np.frombuffer(sample[name], np.uint8), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.ndim != 2 or not set(np.unique(raw).tolist()) <= {0, 255}:
            raise UserError(f"{path}: sample {trip.key} field {name} is not a single-channel 0/255 mask")
