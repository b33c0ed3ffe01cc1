"""Streaming readers of evaluation data: datagen output folders, shard lists/globs, plain folders.

A data spec ``D`` is one of

* a datagen output folder (``manifest.json``): the shards of one split (``test`` by default);
* a shard path, glob (``out/*.tar``), brace list (``out/test-{000000..000009}.tar``), a folder of
  ``.tar``, or a ``.txt`` shard list (one path or glob per line, relative to the list file);
* a plain folder of unpacked samples: ``KEY.start.jpg|png``, ``KEY.end.jpg|png``, ``KEY.mask.png``,
  optionally ``KEY.objmask.png`` and ``KEY.json`` (any image size; masks binarised at > 127).

Nothing is held in memory beyond a small decode window: samples are read one at a time (tar members
in stream order, plain files on demand) and decoded by a few threads (cv2 releases the GIL).

Bad items never stop an evaluation. A corrupt image, a missing field, a mask of the wrong size, a
missing or truncated shard each raise :class:`~slotnet.errors.SampleError` internally; the reader
skips the item, counts it in a :class:`SkipReport` and keeps the message (which names the shard or
file, the key and the field).
"""
from __future__ import annotations

import json
import os
import sys
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np

from slotnet.errors import SampleError, UserError
from slotnet.imageio import decode_image, decode_mask
from slotnet.shardio import (
    MANIFEST_NAME,
    SHARD_LIST_SUFFIXES,
    ShardReadError,
    is_manifest_folder,
    iter_tar_samples,
    manifest_splits,
    resolve_shards,
    split_member_name,
)
from slotnet.shardio import manifest_count as manifest_count
from slotnet.triplets import decode_triplet, is_plain_folder

# Field names a sample may carry (after slotnet.shardio.normalise_field: lower case, .jpeg -> .jpg).
START_FIELDS = ("start.jpg", "start.png")
END_FIELDS = ("end.jpg", "end.png")
KNOWN_FIELDS = frozenset(START_FIELDS + END_FIELDS + ("mask.png", "objmask.png", "json"))
MAX_KEPT_MESSAGES = 200


@dataclass
class SkipReport:
    """Counts skipped items and keeps the first :data:`MAX_KEPT_MESSAGES` messages.

    ``echo`` prints each message to stderr as ``warning: skipped ...`` (the first 20, then a count).
    """

    count: int = 0
    messages: list[str] = field(default_factory=list)
    echo: bool = False

    def add(self, message: str) -> None:
        self.count += 1
        if len(self.messages) < MAX_KEPT_MESSAGES:
            self.messages.append(message)
        if self.echo:
            if self.count <= 20:
                print(f"warning: skipped {message}", file=sys.stderr)
            elif self.count == 21:
                print("warning: more samples skipped (all are counted in the report)", file=sys.stderr)

    def to_dict(self) -> dict[str, Any]:
        return {"count": self.count, "samples": list(self.messages)}


@dataclass
class RawSample:
    """One sample as encoded bytes per field (``start.jpg``, ``mask.png``, ``json`` ...).

    ``origin`` is the shard path, or the plain folder; ``names`` maps field -> file name for plain folders.
    """

    key: str
    origin: str
    fields: dict[str, bytes]
    names: dict[str, str] = field(default_factory=dict)

    @property
    def label(self) -> str:
        return f"{self.origin}:{self.key}"

    def field_label(self, name: str) -> str:
        """How a field is named in a message: the file for plain folders, ``shard:key field`` otherwise."""
        if name in self.names:
            return self.names[name]
        return f"sample {self.label} field {name}"


@dataclass
class EvalSample:
    """A decoded sample, with only the representations the evaluated methods need.

    ``start``/``end``: RGB uint8 (H, W, 3) or None; ``start_gray``/``end_gray``: the decoder's luma,
    uint8 (H, W) or None; ``slot_mask``/``object_mask``: bool (H, W). ``start_bytes`` (the encoded
    start image) lets the contact sheet show a colour start without keeping decoded images around.
    """

    key: str
    origin: str
    slot_mask: np.ndarray
    object_mask: np.ndarray | None
    meta: dict[str, Any]
    start: np.ndarray | None = None
    end: np.ndarray | None = None
    start_gray: np.ndarray | None = None
    end_gray: np.ndarray | None = None
    start_bytes: bytes = b""

    @property
    def task(self) -> str | None:
        task = self.meta.get("task")
        return str(task) if task is not None else None

    @property
    def label(self) -> str:
        return f"{self.origin}:{self.key}"

    @property
    def shape(self) -> tuple[int, int]:
        height, width = self.slot_mask.shape[:2]
        return int(height), int(width)


# --------------------------------------------------------------------------------------------- shards


def _iter_tar(path: str, report: SkipReport) -> Iterator[RawSample]:
    """Samples of one tar shard in stream order; a missing, corrupt or truncated shard is reported."""
    try:
        for sample in iter_tar_samples(path):
            key = sample.pop("__key__")
            sample.pop("__url__", None)
            yield RawSample(key, path, sample)
    except ShardReadError as err:
        report.add(str(err))


# --------------------------------------------------------------------------------------- plain folders


def plain_folder_keys(folder: str | Path) -> dict[str, dict[str, str]]:
    """key -> {field: file name} for a plain folder (one directory listing, no file is read)."""
    keys: dict[str, dict[str, str]] = {}
    with os.scandir(folder) as entries:
        for entry in entries:
            if not entry.is_file():
                continue
            parts = split_member_name(entry.name)
            if parts is None or parts[1] not in KNOWN_FIELDS:
                continue
            keys.setdefault(parts[0], {})[parts[1]] = entry.name
    # A lone KEY.json (e.g. results written next to the frames) is not a sample.
    return {key: names for key, names in sorted(keys.items()) if set(names) != {"json"}}


def _iter_plain(folder: str, report: SkipReport) -> Iterator[RawSample]:
    for key, names in plain_folder_keys(folder).items():
        fields: dict[str, bytes] = {}
        paths = {name: os.path.join(folder, file) for name, file in names.items()}
        try:
            for name, file_path in paths.items():
                with open(file_path, "rb") as handle:
                    fields[name] = handle.read()
        except OSError as err:
            report.add(f"{err.filename}: cannot read ({err.strerror})")
            continue
        yield RawSample(key, folder, fields, paths)


# ------------------------------------------------------------------------------------------- decoding


def _first(raw: RawSample, names: tuple[str, ...]) -> str:
    for name in names:
        if raw.fields.get(name) is not None:
            return name
    if raw.names:  # plain folder: name the file that is missing
        raise SampleError(f"{os.path.join(raw.origin, raw.key)}.{names[0]}: missing (sample {raw.key})")
    raise SampleError(f"sample {raw.label}: missing field {names[0]}")


def _decode_gray(data: bytes, name: str) -> np.ndarray:
    """The decoder's luma: for JPEG, libjpeg's Y channel (no chroma decode, about 25% faster)."""
    buf = np.frombuffer(data, dtype=np.uint8)
    gray = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE) if buf.size else None
    if gray is None:
        raise SampleError(f"{name}: not a decodable image ({len(data)} bytes)")
    return gray


def decode_sample(raw: RawSample, color: bool = True, gray: bool = False) -> EvalSample:
    """Decode the fields the methods need: RGB start/end when ``color``, decoder luma when ``gray``.

    Raises :class:`SampleError` naming the shard/file, key and field for a missing field, an
    undecodable image, start/end of different sizes, a mask of the wrong size or invalid json.
    """
    start_name = _first(raw, START_FIELDS)
    end_name = _first(raw, END_FIELDS)
    _first(raw, ("mask.png",))
    sample: EvalSample
    if color and not raw.names:
        # Shards: the foundation decoder (its messages name the shard, key and field).
        triplet = decode_triplet({"__key__": raw.key, **raw.fields}, raw.origin)
        if not isinstance(triplet.meta, dict):
            raise SampleError(f"sample {raw.label} field json: not a JSON object")
        sample = EvalSample(raw.key, raw.origin, triplet.slot_mask, triplet.object_mask, triplet.meta,
                            start=triplet.start, end=triplet.end)
    else:
        start = end = None
        if color:
            start = decode_image(raw.fields[start_name], raw.field_label(start_name))
            end = decode_image(raw.fields[end_name], raw.field_label(end_name))
            shape = start.shape[:2]
            end_shape = end.shape[:2]
        else:
            gray_start = _decode_gray(raw.fields[start_name], raw.field_label(start_name))
            gray_end = _decode_gray(raw.fields[end_name], raw.field_label(end_name))
            shape, end_shape = gray_start.shape[:2], gray_end.shape[:2]
        if shape != end_shape:
            raise SampleError(f"sample {raw.label}: start is {shape[1]}x{shape[0]} but end is {end_shape[1]}x{end_shape[0]}")
        slot_mask = decode_mask(raw.fields["mask.png"], raw.field_label("mask.png"), shape)
        object_mask = None
        if raw.fields.get("objmask.png") is not None:
            object_mask = decode_mask(raw.fields["objmask.png"], raw.field_label("objmask.png"), shape)
        meta: dict[str, Any] = {}
        if raw.fields.get("json") is not None:
            try:
                meta = json.loads(raw.fields["json"])
            except (ValueError, UnicodeDecodeError):
                raise SampleError(f"{raw.field_label('json')}: not valid JSON") from None
            if not isinstance(meta, dict):
                raise SampleError(f"{raw.field_label('json')}: not a JSON object")
        sample = EvalSample(raw.key, raw.origin, slot_mask, object_mask, meta, start=start, end=end)
        if not color:
            sample.start_gray, sample.end_gray = gray_start, gray_end
    if gray and sample.start_gray is None:
        sample.start_gray = _decode_gray(raw.fields[start_name], raw.field_label(start_name))
        sample.end_gray = _decode_gray(raw.fields[end_name], raw.field_label(end_name))
    sample.start_bytes = raw.fields[start_name]
    return sample


# ------------------------------------------------------------------------------------------ data specs


def describe_data(spec: str, split: str = "test") -> tuple[str, list[str]]:
    """(``"plain"`` | ``"shards"``, sources): the plain folder, or the shard paths of ``spec``
    (:func:`slotnet.shardio.resolve_shards`: folders, globs, brace lists, ``.txt`` lists).

    Raises :class:`UserError` when the spec names nothing readable (no file, empty split).
    """
    text = str(spec)
    path = Path(text)
    if is_plain_folder(path):
        return "plain", [text]
    if path.is_dir() and not is_manifest_folder(path) and not any(path.glob("*.tar")):
        raise UserError(f"data {text}: folder has no {MANIFEST_NAME}, no .tar shards and no KEY.start.* files")
    shards = resolve_shards(text, split)
    if not shards and is_manifest_folder(path):
        present = ", ".join(manifest_splits(path)) or "none"
        raise UserError(f"{path / MANIFEST_NAME}: no shards of split {split!r} (splits present: {present})")
    if not shards and path.suffix.lower() in SHARD_LIST_SUFFIXES:
        raise UserError(f"data {text}: the shard list names no shards of split {split!r}")
    return "shards", shards


def iter_raw_samples(spec: str, split: str = "test", report: SkipReport | None = None) -> Iterator[RawSample]:
    """Encoded samples of ``spec`` one at a time; bad shards/files are counted in ``report``."""
    report = report if report is not None else SkipReport()
    kind, sources = describe_data(spec, split)
    if kind == "plain":
        yield from _iter_plain(sources[0], report)
        return
    for shard in sources:
        yield from _iter_tar(shard, report)


def iter_samples(
    spec: str,
    split: str = "test",
    color: bool = True,
    gray: bool = False,
    workers: int = 2,
    report: SkipReport | None = None,
) -> Iterator[EvalSample]:
    """Decoded samples of ``spec`` in order; bad samples are skipped and counted in ``report``.

    Decoding runs on ``workers`` threads with a bounded look-ahead of ``4 * workers`` samples, so
    memory stays flat whatever the dataset size.
    """
    report = report if report is not None else SkipReport()
    raw_iter = iter_raw_samples(spec, split, report)
    if workers <= 0:
        for raw in raw_iter:
            try:
                yield decode_sample(raw, color, gray)
            except SampleError as err:
                report.add(str(err))
        return
    window: deque[Future[EvalSample]] = deque()
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="slotnet-decode") as pool:
        try:
            for raw in raw_iter:
                window.append(pool.submit(decode_sample, raw, color, gray))
                while len(window) >= 4 * workers:
                    result = _collect(window.popleft(), report)
                    if result is not None:
                        yield result
            while window:
                result = _collect(window.popleft(), report)
                if result is not None:
                    yield result
        finally:
            for future in window:
                future.cancel()


def _collect(future: Future[EvalSample], report: SkipReport) -> EvalSample | None:
    try:
        return future.result()
    except SampleError as err:
        report.add(str(err))
        return None
