"""Reproducible webdataset shards, written under a temporary name and renamed when complete.

A shard ``{split}-{rank:03d}-{index:06d}.tar`` is first written as a temporary sibling
(:func:`slotnet.fsutil.atomic_path`: ``<name>.<random>.tmp``); only a fully written, closed and
fsynced file gets its final name, so a ``*.tar`` file in an output folder is always complete. Tar
headers are fixed (mtime 0, uid/gid 0, user/group "datagen", mode 0444) and the members of a sample
are in sorted field order, so the same samples give byte-identical shards.

The layout is ``webdataset.TarWriter``'s (``<key>.<field>`` members, fields sorted, plain USTAR
stream mode), written with :mod:`tarfile` directly: importing webdataset imports torch, which costs
3-5 s in every build process and spawn worker (tests check webdataset reads these shards). Shards
are read back with :func:`slotnet.shardio.iter_tar_samples`, the project's one tar reader.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import tarfile
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, cast

from slotnet.fsutil import atomic_path

FIXED_MTIME = 0


def shard_name(split: str, rank: int, index: int) -> str:
    return f"{split}-{rank:03d}-{index:06d}.tar"


class _HashingFile:
    """A write-only file object that sha256-hashes and counts what goes through it."""

    def __init__(self, path: Path) -> None:
        self._file = open(path, "wb")  # closed in close()
        self.sha256 = hashlib.sha256()
        self.nbytes = 0

    def write(self, data: bytes) -> int:
        self.sha256.update(data)
        self.nbytes += len(data)
        return self._file.write(data)

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()  # atomic_path fsyncs the file before it renames it


@dataclass(frozen=True)
class ShardInfo:
    name: str
    count: int
    sha256: str
    bytes: int


class ShardWriter:
    """Write one shard: ``with ShardWriter(path) as w:``, ``w.write(sample)`` for each sample dict
    (bytes values), ``info = w.finish()``.

    ``finish()`` closes the tar and returns its count, sha256 and size; the end of the block then
    gives it its final name (fsynced first), so the caller can record the shard before it appears.
    Leaving the block through an exception removes the temporary file and leaves ``path`` as it was.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.count = 0
        self._info: ShardInfo | None = None
        self._stack: contextlib.ExitStack | None = None

    def __enter__(self) -> "ShardWriter":
        with contextlib.ExitStack() as stack:
            # an OSError here is a UserError naming the shard, and the temporary is removed
            self.tmp_path = stack.enter_context(atomic_path(self.path))
            self._stream = _HashingFile(self.tmp_path)
            stack.callback(self._stream.close)
            # the tar stream only calls write() and close(): a hashing file is enough
            self._tar = tarfile.open(fileobj=cast(IO[bytes], self._stream), mode="w|", format=tarfile.USTAR_FORMAT)
            self._stack = stack.pop_all()
        return self

    def write(self, sample: dict[str, Any]) -> None:
        """One sample: ``__key__`` plus field -> bytes; members ``<key>.<field>`` in sorted field order."""
        key = sample["__key__"]
        for field_name in sorted(k for k in sample if not k.startswith("_")):
            data = sample[field_name]
            if isinstance(data, str):
                data = data.encode("utf-8")
            if not isinstance(data, (bytes, bytearray, memoryview)):
                raise ValueError(f"sample {key} field {field_name}: expected bytes, got {type(data).__name__}")
            info = tarfile.TarInfo(f"{key}.{field_name}")
            info.size = len(data)
            info.mtime = FIXED_MTIME
            info.mode = 0o444
            info.uname = info.gname = "datagen"
            self._tar.addfile(info, io.BytesIO(data))
        self.count += 1

    def finish(self) -> ShardInfo:
        """Close the tar (the shard keeps its temporary name until the block ends); returns count, sha256 and size."""
        if self._info is None:
            self._tar.close()
            self._stream.close()
            self._info = ShardInfo(self.path.name, self.count, self._stream.sha256.hexdigest(), self._stream.nbytes)
        return self._info

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        stack, self._stack = self._stack, None
        if stack is None:
            return
        if exc_type is None:
            self.finish()
            stack.close()  # atomic_path fsyncs the file and renames it to its final name
            return
        with contextlib.suppress(OSError, ValueError, tarfile.TarError):  # the temporary file goes anyway
            self._tar.close()
        stack.__exit__(exc_type, exc, tb)  # closes the file; atomic_path removes it; the exception propagates


def file_sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
