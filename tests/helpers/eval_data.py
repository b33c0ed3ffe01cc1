"""Evaluation datasets for tests: random triplets written as plain folders, shards and manifests."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import webdataset as wds

from slotnet.triplets import encode_triplet


def make_triplets(count: int, seed: int = 0, objmask: bool = True) -> list[dict]:
    """Synthetic triplets of varied sizes: a textured table, an object placed in the slot at the end.

    The object only partly covers the slot and its contrast varies, and the background carries
    noise close to the threshold, so image-diff and object-mask give different, non-trivial scores.
    """
    rng = np.random.default_rng(seed)
    triplets = []
    for index in range(count):
        height, width = int(rng.integers(36, 80)), int(rng.integers(36, 80))
        base = rng.integers(60, 200, size=3)
        start = np.clip(base + rng.normal(0, 18, (height, width, 3)), 0, 255).astype(np.uint8)
        speckle = rng.integers(-40, 41, (height, width, 1)) * (rng.random((height, width, 1)) < 0.05)
        end = np.clip(start.astype(np.int16) + speckle, 0, 255).astype(np.uint8)
        y0, x0 = int(rng.integers(0, height - 20)), int(rng.integers(0, width - 20))
        sh, sw = int(rng.integers(8, 20)), int(rng.integers(8, 20))
        slot = np.zeros((height, width), dtype=bool)
        slot[y0:y0 + sh, x0:x0 + sw] = True
        oy, ox = y0 + int(rng.integers(-3, 4)), x0 + int(rng.integers(-3, 4))
        obj = np.zeros((height, width), dtype=bool)
        obj[max(oy, 0):oy + sh, max(ox, 0):ox + sw] = True
        colour = rng.integers(0, 256, size=3)
        end[obj] = colour
        triplets.append({"key": f"case_{index:03d}", "start": start, "end": end, "slot": slot,
                         "obj": obj if objmask else None, "meta": {"task": ["egg", "cup"][index % 2]}})
    return triplets


def write_plain(folder: Path, triplets: list[dict], image_format: str = "mixed") -> Path:
    """Unpacked samples: KEY.start.jpg|png, KEY.end.*, KEY.mask.png, [KEY.objmask.png], KEY.json."""
    folder.mkdir(parents=True, exist_ok=True)
    for index, t in enumerate(triplets):
        ext = {"png": "png", "jpg": "jpg"}.get(image_format, "png" if index % 2 else "jpg")
        for name in ("start", "end"):
            cv2.imwrite(str(folder / f"{t['key']}.{name}.{ext}"), cv2.cvtColor(t[name], cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(folder / f"{t['key']}.mask.png"), t["slot"].astype(np.uint8) * 255)
        if t["obj"] is not None:
            cv2.imwrite(str(folder / f"{t['key']}.objmask.png"), t["obj"].astype(np.uint8) * 255)
        (folder / f"{t['key']}.json").write_text(json.dumps(t["meta"]))
    return folder


def write_shard(path: Path, triplets: list[dict]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with wds.TarWriter(str(path)) as writer:
        for t in triplets:
            writer.write(encode_triplet(t["key"], t["start"], t["end"], t["slot"], t["obj"], t["meta"]))
    return path


def write_manifest(folder: Path, shards: list[tuple[str, str, int]]) -> Path:
    """manifest.json in the documented shape: {"shards": [{"name", "split", "count", "sha256"}]}."""
    entries = [{"name": name, "split": split, "count": count, "sha256": "0" * 64} for name, split, count in shards]
    (folder / "manifest.json").write_text(json.dumps({"shards": entries}))
    return folder / "manifest.json"
