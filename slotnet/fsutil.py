"""Atomic file and folder writes: the one way this project puts an output in place.

A reader (or a resumed run) sees either the old file or the complete new one, never a partial
write: the data goes to a temporary sibling (same folder, so the rename stays on one file
system), is flushed and fsynced, then renamed over the target with :func:`os.replace`.

    atomic_write_json(out / "result.json", result)
    with atomic_path(out / "model.safetensors") as tmp:   # for writers that want a path
        save_file(state, str(tmp))
    with atomic_directory(out / "final") as tmp_dir:      # a folder appears complete or not at all
        model.save_pretrained(tmp_dir)
    publish_directory(shared_tmp_dir, out / "checkpoint-9")  # a folder several processes filled

Missing parent folders are created (``mkdir -p``). A write that fails on the file system
(permission, full disk, a parent that is a file) is a :class:`~slotnet.errors.UserError` naming the
target; the temporary is removed.
"""
from __future__ import annotations

import contextlib
import glob
import json
import os
import re
import shutil
import uuid
from pathlib import Path
from typing import Any, Iterable, Iterator

from slotnet.errors import UserError

TMP_SUFFIX = ".tmp"
# ``<target>.<12 hex>.tmp`` (this module) or ``<target>.tmp`` (the writers it replaced: a resumed run
# still meets their leftovers)
_TEMP_NAME = re.compile(r"(?P<target>.+?)(?:\.[0-9a-f]{12})?" + re.escape(TMP_SUFFIX))


def temp_sibling(path: str | Path) -> Path:
    """A unique ``<name>.<random>.tmp`` next to ``path`` (two writers never share a temporary)."""
    path = Path(path)
    return path.with_name(f"{path.name}.{uuid.uuid4().hex[:12]}{TMP_SUFFIX}")


def temporary_target(name: str) -> str | None:
    """The file name a temporary stands in for (``a.tar.0123456789ab.tmp`` and ``a.tar.tmp`` -> ``a.tar``), else None."""
    match = _TEMP_NAME.fullmatch(name)
    return match.group("target") if match else None


def leftover_temporaries(path: str | Path) -> list[Path]:
    """The temporaries of ``path`` that a killed writer left next to it, sorted (files or folders).

    A resumed run deletes them before it writes ``path`` again; only its own writer may be running.
    """
    path = Path(path)
    candidates = path.parent.glob(glob.escape(path.name) + "*" + TMP_SUFFIX)
    return sorted(p for p in candidates if temporary_target(p.name) == path.name)


def remove_leftover_temporaries(path: str | Path, also: Iterable[Path] = ()) -> list[Path]:
    """Delete the :func:`leftover_temporaries` of ``path`` and the paths in ``also`` (folders with
    their contents, files); returns what was there. For a resumed run, before it writes ``path`` again."""
    removed = []
    for leftover in [*leftover_temporaries(path), *also]:
        if leftover.is_dir() and not leftover.is_symlink():
            shutil.rmtree(leftover)
        elif leftover.is_symlink() or leftover.exists():
            leftover.unlink(missing_ok=True)
        else:
            continue
        removed.append(leftover)
    return removed


def _make_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"cannot create folder {path.parent} for {path}: {err.strerror or err}") from None


def _fsync_dir(folder: Path) -> None:
    """Make the rename itself durable (POSIX); silently skipped where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | Path, *, fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write ``path`` through; on success it is renamed to ``path``.

    For writers that take a file name (``safetensors.save_file``, ``cv2.imwrite``, a tar writer).
    If the block raises, the temporary is removed and ``path`` is left as it was.
    """
    path = Path(path)
    _make_parent(path)
    tmp = temp_sibling(path)
    try:
        yield tmp
        if fsync and tmp.is_file():
            with open(tmp, "rb+") as handle:
                os.fsync(handle.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot write {path}: {err.strerror or err}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if fsync:
        _fsync_dir(path.parent)


def atomic_write_bytes(path: str | Path, data: bytes, *, fsync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``."""
    path = Path(path)
    with atomic_path(path, fsync=False) as tmp:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            if fsync:
                os.fsync(handle.fileno())
    if fsync:
        _fsync_dir(path.parent)
    return path


def atomic_write_text(path: str | Path, text: str, *, encoding: str = "utf-8", fsync: bool = True) -> Path:
    """Write ``text`` to ``path`` atomically; returns ``path``."""
    return atomic_write_bytes(path, text.encode(encoding), fsync=fsync)


def atomic_write_json(
    path: str | Path,
    data: Any,
    *,
    indent: int | None = 2,
    sort_keys: bool = False,
    allow_nan: bool = False,
    fsync: bool = True,
) -> Path:
    """Write ``data`` as JSON (strict by default: NaN/inf are a ``ValueError``) plus a newline, atomically."""
    text = json.dumps(data, indent=indent, sort_keys=sort_keys, allow_nan=allow_nan) + "\n"
    return atomic_write_text(path, text, fsync=fsync)


@contextlib.contextmanager
def atomic_directory(path: str | Path, *, replace: bool = True) -> Iterator[Path]:
    """Yield an empty temporary folder; on success it becomes ``path`` (replacing an old ``path``).

    An existing ``path`` is moved aside first and deleted only after the new folder is in place,
    so at every moment either the old or the new complete folder exists under a known name.
    With ``replace=False`` an existing ``path`` is a :class:`UserError`. If the block raises, the
    temporary folder is deleted and ``path`` is left as it was.
    """
    path = Path(path)
    _make_parent(path)
    if path.exists() and not replace:
        raise UserError(f"{path} already exists")
    tmp = temp_sibling(path)
    try:
        tmp.mkdir()
        yield tmp
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise UserError(f"cannot write folder {path}: {err.strerror or err}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        publish_directory(tmp, path)
    except UserError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def publish_directory(complete: str | Path, path: str | Path) -> Path:
    """Rename the complete folder ``complete`` to ``path`` (same file system), replacing an older ``path``.

    For a folder that several processes fill under a name they agree on (a training checkpoint);
    :func:`atomic_directory` is this plus the temporary. An existing ``path`` is moved aside first and
    deleted only after the new folder is in place, so either the old or the new complete folder is
    there under ``path``. A failed rename is a :class:`UserError` (the old folder is put back).
    """
    complete, path = Path(complete), Path(path)
    old: Path | None = None
    try:
        if path.exists():
            old = temp_sibling(path)
            os.replace(path, old)
        os.replace(complete, path)
    except OSError as err:
        if old is not None and not path.exists():
            os.replace(old, path)  # put the previous folder back
            old = None
        raise UserError(f"cannot write folder {path}: {err.strerror or err}") from None
    _fsync_dir(path.parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return path


def read_json_object(path: str | Path) -> dict[str, Any]:
    """The JSON object in ``path``; :class:`UserError` naming the file when it is unreadable, not
    JSON, or not an object (the one reader of project JSON files that a user may hand in)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as err:  # JSONDecodeError is a ValueError
        raise UserError(f"{path}: not valid JSON ({err})") from None
    except OSError as err:
        raise UserError(f"{path}: cannot read ({err.strerror or err})") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: the top level must be a JSON object")
    return data
