"""The triplet format shared by datagen (writer), train (loader) and evaluate (reader).

A webdataset sample is one (start, end, slot mask) triplet::

    __key__      "egg_in_egg_carton_0003_s02_a017"   (no dots: webdataset splits keys at the first dot)
    start.jpg    RGB start frame, the slot still empty
    end.jpg      RGB end frame, the pick object placed in the slot
    mask.png     the slot, single channel 0/255 (written as a 1-bit grey PNG), same size as the images
    objmask.png  the pick object in the end frame, 0/255 (optional for user data)
    json         metadata: task, source_id, slot_id, aug_index, seed, transform, backends, prompt, ...

Plain folders use the same names unpacked: ``KEY.start.jpg|png``, ``KEY.end.jpg|png``,
``KEY.mask.png`` and optionally ``KEY.objmask.png`` and ``KEY.json``.

Field names are compared after :func:`slotnet.shardio.normalise_field` (lower case, ``.jpeg`` is
``.jpg``), so ``start.jpeg`` members decode like ``start.jpg`` everywhere.

A datagen output folder holds ``manifest.json`` with a ``shards`` list of
``{"name", "split", "count", "sha256"}``; :func:`slotnet.shardio.resolve_shards` turns any shard
spec into shard paths (``MANIFEST_NAME``, ``read_manifest`` and ``resolve_shards`` are re-exported
here for older imports).
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from slotnet.errors import SampleError
from slotnet.imageio import decode_image, decode_mask, encode_jpeg, encode_mask_png
from slotnet.shardio import MANIFEST_NAME, normalise_fields
from slotnet.shardio import read_manifest as read_manifest
from slotnet.shardio import resolve_shards as resolve_shards

SPLITS = ("train", "val", "test")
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
    *,
    start_jpeg: bytes | None = None,
    end_jpeg: bytes | None = None,
) -> dict[str, Any]:
    """Build the webdataset sample dict for one triplet (bytes for every field).

    ``start_jpeg`` / ``end_jpeg``: that frame's JPEG, already encoded (a camera's, at its own
    quality), stored as it is; ``start`` / ``end`` are then the frames it was encoded from (their
    shapes are checked). Otherwise the frame is encoded at ``jpeg_quality``."""
    check_key(key)
    if start.shape != end.shape or start.shape[:2] != slot_mask.shape:
        raise ValueError(f"{key}: start {start.shape}, end {end.shape} and mask {slot_mask.shape} disagree")
    sample: dict[str, Any] = {
        "__key__": key,
        "start.jpg": start_jpeg if start_jpeg is not None else encode_jpeg(start, jpeg_quality),
        "end.jpg": end_jpeg if end_jpeg is not None else encode_jpeg(end, jpeg_quality),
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
    sample = normalise_fields(sample)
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


def is_plain_folder(path: str | Path) -> bool:
    """True for a folder of unpacked triplets (``KEY.start.*`` files) rather than shards."""
    p = Path(path)
    return p.is_dir() and not (p / MANIFEST_NAME).is_file() and any(p.glob("*.start.*"))
