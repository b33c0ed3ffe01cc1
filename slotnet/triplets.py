"""The triplet format shared by datagen (writer), train (loader) and evaluate (reader).

A webdataset sample is one (start, end, slot mask) triplet::

    __key__      "egg_in_egg_carton_0003_s02_a017"   (no dots: webdataset splits keys at the first dot)
    start.jpg    RGB start frame, the slot still empty
    end.jpg      RGB end frame, the pick object placed in the slot
    mask.png     the slot, single channel 0/255, same size as the images
    objmask.png  the pick object in the end frame, 0/255 (optional for user data)
    json         metadata: task, source_id, slot_id, aug_index, seed, transform, backends, prompt, ...

Plain folders use the same names unpacked: ``KEY.start.jpg|png``, ``KEY.end.jpg|png``,
``KEY.mask.png`` and optionally ``KEY.objmask.png`` and ``KEY.json``.

A datagen output folder holds ``manifest.json`` with a ``shards`` list of
``{"name", "split", "count", "sha256"}``; :func:`resolve_shards` turns any data spec into shard paths.
"""
from __future__ import annotations

import glob
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from slotnet.errors import SampleError, UserError
from slotnet.imageio import decode_image, decode_mask, encode_jpeg, encode_mask_png

MANIFEST_NAME = "manifest.json"
SPLITS = ("train", "val", "test")
REQUIRED_FIELDS = ("start.jpg", "end.jpg", "mask.png")
_KEY_RE = re.compile(r"^[A-Za-z0-9_\-]+$")


@dataclass
class Triplet:
    """One decoded sample. Images are RGB uint8 (H, W, 3); masks are bool (H, W)."""

    key: str
    start: np.ndarray
    end: np.ndarray
    slot_mask: np.ndarray
    object_mask: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def task(self) -> str | None:
        return self.meta.get("task")


def check_key(key: str) -> str:
    """Keys must be non-empty and contain only letters, digits, '_' and '-' (never a dot)."""
    if not key or not _KEY_RE.match(key):
        raise ValueError(f"invalid sample key {key!r}: use letters, digits, '_' and '-' only (no dots)")
    return key


def slugify(text: str) -> str:
    """'egg in egg carton' -> 'egg_in_egg_carton' (safe as part of a sample key)."""
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_").lower()


def encode_triplet(
    key: str,
    start: np.ndarray,
    end: np.ndarray,
    slot_mask: np.ndarray,
    object_mask: np.ndarray | None,
    meta: dict[str, Any],
    jpeg_quality: int = 95,
) -> dict[str, Any]:
    """Build the webdataset sample dict for one triplet (bytes for every field)."""
    check_key(key)
    if start.shape != end.shape or start.shape[:2] != slot_mask.shape:
        raise ValueError(f"{key}: start {start.shape}, end {end.shape} and mask {slot_mask.shape} disagree")
    sample: dict[str, Any] = {
        "__key__": key,
        "start.jpg": encode_jpeg(start, jpeg_quality),
        "end.jpg": encode_jpeg(end, jpeg_quality),
        "mask.png": encode_mask_png(slot_mask),
        "json": json.dumps(meta, sort_keys=True).encode(),
    }
    if object_mask is not None:
        sample["objmask.png"] = encode_mask_png(object_mask)
    return sample


def _field(sample: dict[str, Any], names: Sequence[str]) -> tuple[str, bytes] | None:
    for name in names:
        if name in sample and sample[name] is not None:
            return name, sample[name]
    return None


def decode_triplet(sample: dict[str, Any], origin: str = "") -> Triplet:
    """Decode a raw webdataset sample (bytes per field) into a :class:`Triplet`.

    Raises :class:`SampleError` naming the sample key, the shard (``origin`` or ``__url__``) and the
    field, for a missing field, an undecodable image, or a mask of the wrong size.
    """
    key = str(sample.get("__key__", "?"))
    where = origin or str(sample.get("__url__", ""))
    label = f"{where}:{key}" if where else key
    fields = {}
    for logical, names in (("start", ("start.jpg", "start.png")), ("end", ("end.jpg", "end.png")), ("mask", ("mask.png",))):
        found = _field(sample, names)
        if found is None:
            raise SampleError(f"sample {label}: missing field {names[0]}")
        fields[logical] = found
    start = decode_image(fields["start"][1], f"sample {label} field {fields['start'][0]}")
    end = decode_image(fields["end"][1], f"sample {label} field {fields['end'][0]}")
    if start.shape != end.shape:
        raise SampleError(f"sample {label}: start is {start.shape[1]}x{start.shape[0]} but end is {end.shape[1]}x{end.shape[0]}")
    slot_mask = decode_mask(fields["mask"][1], f"sample {label} field mask.png", start.shape[:2])
    object_mask = None
    if sample.get("objmask.png") is not None:
        object_mask = decode_mask(sample["objmask.png"], f"sample {label} field objmask.png", start.shape[:2])
    meta: dict[str, Any] = {}
    if sample.get("json") is not None:
        try:
            meta = json.loads(sample["json"])
        except (ValueError, UnicodeDecodeError):
            raise SampleError(f"sample {label} field json: not valid JSON") from None
    return Triplet(key, start, end, slot_mask, object_mask, meta)


def read_manifest(folder: str | Path) -> dict[str, Any]:
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        raise UserError(f"{folder} is not a datagen output folder (no {MANIFEST_NAME})")
    try:
        manifest = json.loads(path.read_text())
    except ValueError as err:
        raise UserError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("shards"), list):
        raise UserError(f"{path}: field 'shards' is missing or not a list")
    return manifest


def resolve_shards(spec: str | Path | Sequence[str | Path], split: str | None = None) -> list[str]:
    """Turn a data spec into a sorted list of shard paths.

    ``spec`` is a datagen output folder (its manifest's shards of ``split``), a glob or brace-free
    path of ``.tar`` files, or a list of those. Raises :class:`UserError` when nothing matches.
    """
    if isinstance(spec, (list, tuple)):
        out: list[str] = []
        for item in spec:
            out.extend(resolve_shards(item, split))
        return out
    text = str(spec)
    path = Path(text)
    if path.is_dir() and (path / MANIFEST_NAME).is_file():
        manifest = read_manifest(path)
        names = [s["name"] for s in manifest["shards"] if split is None or s.get("split") == split]
        return [str(path / n) for n in sorted(names)]
    if path.is_dir():
        shards = sorted(glob.glob(str(path / "*.tar")))
        if shards:
            return shards
        raise UserError(f"{text}: folder has no {MANIFEST_NAME} and no .tar shards")
    matches = sorted(glob.glob(text))
    if not matches:
        raise UserError(f"data {text!r} matches no shard file or folder")
    return matches


def is_plain_folder(path: str | Path) -> bool:
    """True for a folder of unpacked triplets (``KEY.start.*`` files) rather than shards."""
    p = Path(path)
    return p.is_dir() and not (p / MANIFEST_NAME).is_file() and any(p.glob("*.start.*"))
