"""One writer per output folder: an ``fcntl.flock`` on a lock file inside it.

    with FolderLock(out / ".datagen-rank0.lock", f"--out {out}", "datagen build"):
        ...   # a second process on the same folder gets a UserError naming this one's pid

The lock is the kernel's: it goes away with the process that holds it (a killed run leaves a lock
file, never a held lock), so a resumed run just takes it again. The file holds the holder's pid,
for the message. Within one process the lock is re-entrant (tests run several jobs one after the
other on one folder); it is released when its last holder releases it.
"""
from __future__ import annotations

import fcntl
import os
import threading
from pathlib import Path
from types import TracebackType
from typing import IO

from slotnet.errors import UserError

_HELD: dict[Path, tuple[IO[str], int]] = {}  # lock file -> (open handle, holders in this process)
_HELD_LOCK = threading.Lock()


class FolderLock:
    """An exclusive, non-blocking lock on ``path`` (created, with missing folders), for the job ``job``.

    ``where`` names the option and folder in the error (``--out D``, ``output_dir runs/x``).
    """

    def __init__(self, path: str | Path, where: str, job: str) -> None:
        self.path = Path(path).absolute()
        self.where, self.job = where, job
        self.held = False

    def acquire(self) -> "FolderLock":
        with _HELD_LOCK:
            if self.path in _HELD:
                handle, count = _HELD[self.path]
                _HELD[self.path] = (handle, count + 1)
                self.held = True
                return self
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                handle = open(self.path, "a+", encoding="ascii")  # held open while the lock is held
            except OSError as err:
                raise UserError(f"{self.where}: cannot create the lock file {self.path} ({err.strerror})") from None
            try:
                fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.seek(0)
                other = handle.read().strip() or "unknown"
                handle.close()
                raise UserError(f"{self.where}: another {self.job} (pid {other}) is writing there ({self.path}); "
                                "wait for it to finish or use another folder") from None
            handle.seek(0)
            handle.truncate()
            handle.write(f"{os.getpid()}\n")
            handle.flush()
            _HELD[self.path] = (handle, 1)
            self.held = True
            return self

    def release(self) -> None:
        """Give the lock back (the file stays: removing it would race with the next holder)."""
        if not self.held:
            return
        self.held = False
        with _HELD_LOCK:
            handle, count = _HELD[self.path]
            if count > 1:
                _HELD[self.path] = (handle, count - 1)
                return
            del _HELD[self.path]
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)
            handle.close()

    def __enter__(self) -> "FolderLock":
        return self.acquire()

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None, trace: TracebackType | None) -> None:
        self.release()
