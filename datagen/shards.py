"""Reproducible webdataset shards, written under a temporary name and renamed when complete.

A shard ``{split}-{rank:03d}-{index:06d}.tar`` is first written as ``<name>.tmp``; only a fully
written, closed and fsynced file gets its final name, so a ``*.tar`` file in an output folder is
always complete. Tar headers are fixed (mtime 0, uid/gid 0, user/group "datagen", mode 0444) and the
members of a sample are in sorted field order, so the same samples give byte-identical shards.

The layout is ``webdataset.TarWriter``'s (``<key>.<field>`` members, fields sorted, plain USTAR
stream mode), written with :mod:`tarfile` directly: importing webdataset imports torch, which costs
3-5 s in every build process and spawn worker (tests check webdataset reads these shards).
"""
from __future__ import annotations

import hashlib
import io
import os
import tarfile
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Iterator, cast

from slotnet.errors import SampleError, UserError

TMP_SUFFIX = ".tmp"
FIXED_MTIME = 0


def shard_name(split: str, rank: int, index: int) -> str:
    return f"{split}-{rank:03d}-{index:06d}.tar"


class _HashingFile:
    """A write-only file object that sha256-hashes and counts what goes through it."""

    def __init__(self, path: Path) -> None:
        self._file = open(path, "wb")  # closed in close(), after the fsync
        self.sha256 = hashlib.sha256()
        self.nbytes = 0

    def write(self, data: bytes) -> int:
        self.sha256.update(data)
        self.nbytes += len(data)
        return self._file.write(data)

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()


@dataclass(frozen=True)
class ShardInfo:
    name: str
    count: int
    sha256: str
    bytes: int


class ShardWriter:
    """Write one shard: ``write(sample)`` for each sample dict (bytes values), then ``finish()``.

    Leaving the ``with`` block through an exception removes the temporary file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.tmp_path = self.path.with_name(self.path.name + TMP_SUFFIX)
        try:
            self._stream = _HashingFile(self.tmp_path)
        except OSError as err:
            raise UserError(f"cannot write shard {self.tmp_path}: {err.strerror}") from None
        # the tar stream only calls write() and close(): a hashing file is enough
        self._tar = tarfile.open(fileobj=cast(IO[bytes], self._stream), mode="w|", format=tarfile.USTAR_FORMAT)
        self.count = 0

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
        """Close, fsync and rename to the final name; returns count, sha256 and size."""
        self._tar.close()
        self._stream.close()
        os.replace(self.tmp_path, self.path)
        return ShardInfo(self.path.name, self.count, self._stream.sha256.hexdigest(), self._stream.nbytes)

    def abort(self) -> None:
        try:
            self._tar.close()
        except (OSError, ValueError, tarfile.TarError):  # best effort on the error path: the temporary file goes anyway
            pass
        self._stream.close()
        self.tmp_path.unlink(missing_ok=True)

    def __enter__(self) -> "ShardWriter":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if exc_type is not None:
            self.abort()


def file_sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def iter_shard_samples(path: str | Path) -> Iterator[dict[str, Any]]:
    """Raw samples (``__key__`` + field -> bytes) of a shard, in file order.

    A missing, truncated or corrupt file raises :class:`SampleError` naming the file (one line, exit 2
    from the CLIs), after the samples before the damage were yielded.
    """
    current: dict[str, Any] | None = None
    try:
        with tarfile.open(path, "r|") as tar:
            for member in tar:
                if not member.isfile():
                    continue
                key, _, field = member.name.partition(".")
                fh = tar.extractfile(member)
                data = fh.read() if fh is not None else b""
                if len(data) != member.size:
                    raise EOFError(f"member {member.name} is truncated")
                if current is None or current["__key__"] != key:
                    if current is not None:
                        yield current
                    current = {"__key__": key}
                current[field] = data
    except FileNotFoundError:
        raise SampleError(f"{path}: shard file does not exist") from None
    except (tarfile.TarError, EOFError, OSError) as err:
        raise SampleError(f"{path}: truncated or corrupt shard ({err})") from None
    if current is not None:
        yield current
