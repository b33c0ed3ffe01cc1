"""Arrays every process of a build computes the same way from fixed seeds (the procedural
backgrounds' texture pool and surface patterns), computed once per build instead of once per
worker process.

A worker pool's owner makes a temporary folder and hands it to its workers (:func:`share_through`,
in their initializer); it goes with the pool. The first worker that needs an array computes it and
writes it there (atomically); a worker that needs it later reads it instead. Without a folder
(a one-process build) an array is just computed. The bytes are the same either way.
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Callable

import numpy as np

from slotnet.errors import UserError
from slotnet.fsutil import atomic_write_bytes

_FOLDER: Path | None = None


def share_through(folder: str | Path | None) -> None:
    """This process reads and writes shared arrays in ``folder`` (None: computes every one itself)."""
    global _FOLDER
    _FOLDER = None if folder is None else Path(folder)


def shared_array(name: str, compute: Callable[[], np.ndarray]) -> np.ndarray:
    """``compute()``, or the copy of it another process of this build already wrote under ``name``
    (a file name: letters, digits, ``-``, ``_``, ``.``)."""
    if _FOLDER is None:
        return compute()
    path = _FOLDER / f"{name}.npy"
    try:
        with open(path, "rb") as f:
            return np.load(f, allow_pickle=False)
    except FileNotFoundError:
        pass
    array = compute()
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
    try:
        atomic_write_bytes(path, buffer.getvalue(), fsync=False)  # a lost file is only computed again
    except UserError:
        pass  # the folder is gone (its pool is shutting down): nobody reads it any more
    return array
