"""Shard specs and tar reading: the one resolver and the one tar reader of datagen, train and evaluate.

A shard spec names webdataset tar shards. It is one of (or a list of):

* a datagen output folder (its ``manifest.json``): the shards of one split, or all with ``split=None``;
* a folder of ``*.tar`` files;
* a shard path or a glob (``out/train-*.tar``);
* a brace list (``out/test-{000000..000009}.tar``, ``out/{a,b}.tar``), expanded like webdataset;
* a ``.txt`` / ``.lst`` shard list: one spec per line (path, glob, brace list or folder), relative
  to the list file; ``#`` starts a comment.

Member names follow the webdataset rule: the key is the member name up to the first dot of its
base name, the field is the rest. Fields are normalised so every reader sees the same names:
lower case, and ``.jpeg`` is ``.jpg`` (``start.JPEG`` -> ``start.jpg``).
"""
from __future__ import annotations

import glob
import os
import tarfile
import zlib
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

from slotnet.errors import SampleError, UserError
from slotnet.fsutil import read_json_object

MANIFEST_NAME = "manifest.json"
SHARD_LIST_SUFFIXES = (".txt", ".lst")
ShardSpec = str | Path | Sequence[str | Path]


class ShardReadError(SampleError):
    """A shard that is missing, truncated or corrupt (the message names it and says how far it got)."""


# ------------------------------------------------------------------------------------- member names


def normalise_field(field: str) -> str:
    """A field name as every reader sees it: lower case, ``.jpeg`` -> ``.jpg`` (``Start.JPEG`` -> ``start.jpg``)."""
    field = field.lower()
    if field == "jpeg" or field.endswith(".jpeg"):
        return field[: -len("jpeg")] + "jpg"
    return field


def split_member_name(name: str) -> tuple[str, str] | None:
    """``dir/KEY.start.jpg`` -> (``dir/KEY``, ``start.jpg``) by the webdataset rule; None without a dot."""
    head, _, base = name.rpartition("/")
    if "." not in base:
        return None
    key, _, field = base.partition(".")
    return (f"{head}/{key}" if head else key), normalise_field(field)


def normalise_fields(sample: Mapping[str, Any]) -> dict[str, Any]:
    """A webdataset sample dict with its field names normalised (``__key__``, ``__url__`` ... kept as they are).

    When two names normalise to the same field (``start.jpg`` and ``start.jpeg``) the first one wins.
    """
    out: dict[str, Any] = {}
    for name, value in sample.items():
        field = name if name.startswith("__") else normalise_field(name)
        out.setdefault(field, value)
    return out


# ------------------------------------------------------------------------------------------- manifests


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The ``manifest.json`` of a datagen output folder; :class:`UserError` naming the file when unusable."""
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        raise UserError(f"{folder} is not a datagen output folder (no {MANIFEST_NAME})")
    manifest = read_json_object(path)
    if not isinstance(manifest.get("shards"), list):
        raise UserError(f"{path}: field 'shards' is missing or not a list")
    if not all(isinstance(s, dict) and isinstance(s.get("name"), str) for s in manifest["shards"]):
        raise UserError(f"{path}: every entry of 'shards' needs a 'name'")
    return manifest


def is_manifest_folder(spec: Any) -> bool:
    return isinstance(spec, (str, Path)) and (Path(spec) / MANIFEST_NAME).is_file()


def manifest_count(spec: Any, split: str) -> int | None:
    """Samples of ``split`` that a datagen folder's manifest lists; None when ``spec`` has no manifest
    or a shard of the split has no integer ``count``."""
    if not is_manifest_folder(spec):
        return None
    shards = [s for s in read_manifest(spec)["shards"] if s.get("split") == split]
    if not all(isinstance(s.get("count"), int) for s in shards):
        return None
    return sum(int(s["count"]) for s in shards)


def manifest_splits(spec: str | Path) -> list[str]:
    """The splits present in a datagen folder's manifest, sorted."""
    return sorted({str(s.get("split")) for s in read_manifest(spec)["shards"]})


# ----------------------------------------------------------------------------------------- resolution


def _expand_braces(text: str) -> list[str]:
    if "{" not in text or "}" not in text:
        return [text]
    import braceexpand  # a webdataset dependency: the same expansion webdataset applies to urls

    return list(braceexpand.braceexpand(text))


def _read_shard_list(path: Path) -> list[str]:
    """The specs of a ``.txt`` shard list, made relative to its folder."""
    try:
        lines = [line.split("#", 1)[0].strip() for line in path.read_text().splitlines()]
    except (OSError, UnicodeDecodeError) as err:
        raise UserError(f"shard list {path}: cannot be read ({err})") from None
    entries = [line if os.path.isabs(line) else str(path.parent / line) for line in lines if line]
    if not entries:
        raise UserError(f"shard list {path}: it is empty")
    return entries


def resolve_shards(spec: ShardSpec, split: str | None = None, *, _seen: tuple[str, ...] = ()) -> list[str]:
    """Shard paths of a shard spec (see the module doc), in order: sorted within a glob or folder,
    as listed otherwise. A datagen folder gives the shards of ``split`` (all for None; an empty split
    gives ``[]``). Raises :class:`UserError` naming the spec when it matches nothing.
    """
    if isinstance(spec, (list, tuple)):
        return [shard for item in spec for shard in resolve_shards(item, split, _seen=_seen)]
    text = str(spec)
    path = Path(text)
    if path.is_dir():
        if (path / MANIFEST_NAME).is_file():
            names = [s["name"] for s in read_manifest(path)["shards"] if split is None or s.get("split") == split]
            return [str(path / name) for name in sorted(names)]
        shards = sorted(glob.glob(glob.escape(text) + "/*.tar"))
        if not shards:
            raise UserError(f"data {text}: folder has no {MANIFEST_NAME} and no .tar shards")
        return shards
    if path.is_file() and path.suffix.lower() in SHARD_LIST_SUFFIXES:
        resolved = str(path.resolve())
        if resolved in _seen:
            raise UserError(f"shard list {path}: it includes itself")
        return [s for entry in _read_shard_list(path) for s in resolve_shards(entry, split, _seen=(*_seen, resolved))]
    if path.is_file():
        return [text]
    patterns = _expand_braces(text)
    if len(patterns) > 1:
        return [s for pattern in patterns for s in resolve_shards(pattern, split, _seen=_seen)]
    matches = sorted(glob.glob(text))
    if not matches:
        raise UserError(f"data {text!r} matches no shard file or folder")
    return matches


# ---------------------------------------------------------------------------------------- tar reading


def has_end_marker(path: str | Path) -> bool:
    """An uncompressed tar ends with zero blocks (two 512-byte blocks, then zero padding)."""
    if not str(path).endswith(".tar"):
        return True  # compressed: a truncated stream already raised EOFError
    with open(path, "rb") as handle:
        handle.seek(0, os.SEEK_END)
        size = handle.tell()
        if size < 1024:
            return size == 0
        handle.seek(size - 1024)
        return not any(handle.read(1024))


def iter_tar_samples(path: str | Path) -> Iterator[dict[str, Any]]:
    """Samples of one tar shard in stream order: ``{"__key__", "__url__", field: bytes ...}``.

    Members are grouped by key (webdataset's rule; a repeated field starts a new sample), field
    names are normalised (:func:`normalise_field`), ``__*__`` members and members without a dot
    are ignored. Every complete sample before a problem is yielded; then a missing, truncated or
    corrupt shard raises :class:`ShardReadError` naming the shard, how many samples it gave and
    the incomplete sample that was dropped.
    """
    url = str(path)
    if not os.path.isfile(url):
        raise ShardReadError(f"shard {url}: file does not exist")
    done = 0
    current: dict[str, Any] | None = None
    try:
        with tarfile.open(url, mode="r|*") as tar:
            for member in tar:
                if not member.isfile():
                    continue
                parts = split_member_name(member.name)
                if parts is None or parts[0].rpartition("/")[2].startswith("__"):
                    continue
                key, field = parts
                if current is not None and (key != current["__key__"] or field in current):
                    yield current
                    done += 1
                    current = None
                if current is None:
                    current = {"__key__": key, "__url__": url}
                handle = tar.extractfile(member)
                data = handle.read() if handle is not None else b""
                if len(data) != member.size:
                    raise tarfile.ReadError("unexpected end of data")
                current[field] = data
    except (tarfile.TarError, OSError, EOFError, zlib.error) as err:
        lost = f"; its last, incomplete sample {current['__key__']} was skipped" if current is not None else ""
        raise ShardReadError(f"shard {url}: truncated or corrupt tar after {done} samples ({err}){lost}") from None
    if not has_end_marker(url):
        # Cut at a member boundary: tarfile stops silently, the last sample may lack fields.
        lost = f"; its last, possibly incomplete sample {current['__key__']} was skipped" if current is not None else ""
        raise ShardReadError(f"shard {url}: truncated tar (no end-of-archive blocks) after {done} samples{lost}")
    if current is not None:
        yield current
