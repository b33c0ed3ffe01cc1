"""Several ranks on one output folder: who am I, am I alive, and rank 0 waiting for the others.

Every rank writes its own shards; rank 0 then waits for every planned shard and merges the manifest.
While it builds, each rank rewrites ``.datagen/ranks/<rank>.heartbeat`` (atomically, a beat counter)
every few seconds from a background thread. Rank 0 fails with one line naming the rank when a rank
whose shards are still missing has written a failure marker, or when its heartbeat has not changed
for ``ranks.timeout_s`` seconds by rank 0's own clock (a change of content, not a timestamp, so the
machines' clocks need not agree). Shards already written stay: a rerun of the same command resumes.
"""
from __future__ import annotations

import os
import socket
import threading
import time
from pathlib import Path
from typing import Any, Mapping

from datagen import manifest as mf
from datagen.pipeline.planning import BuildPlan
from slotnet.errors import UserError
from slotnet.fsutil import atomic_write_text


def dist_env() -> tuple[int, int]:
    """(rank, world_size) from RANK/WORLD_SIZE (torchrun, accelerate) or SLURM; (0, 1) otherwise."""
    for rank_key, world_key in (("RANK", "WORLD_SIZE"), ("SLURM_PROCID", "SLURM_NTASKS")):
        if world_key in os.environ:
            try:
                world = int(os.environ[world_key])
                rank = int(os.environ.get(rank_key, "0"))
            except ValueError:
                raise UserError(f"environment: {rank_key}/{world_key} must be integers") from None
            if world < 1 or not 0 <= rank < world:
                raise UserError(f"environment: {rank_key}={rank} is not in [0, {world_key}={world})")
            return rank, world
    return 0, 1


def ranks_dir(out: Path) -> Path:
    return mf.state_dir(out) / "ranks"


def heartbeat_path(out: Path, rank: int) -> Path:
    return ranks_dir(out) / f"{rank}.heartbeat"


def failed_path(out: Path, rank: int) -> Path:
    return ranks_dir(out) / f"{rank}.failed"


def beat_interval(timeout_s: float) -> float:
    """Seconds between beats: five beats per timeout, at most one every 2 s."""
    return max(0.05, min(2.0, timeout_s / 5))


class Heartbeat:
    """``with Heartbeat(out, rank, interval):`` rewrites the rank's heartbeat file every ``interval``
    seconds until the block ends (a daemon thread: numpy, OpenCV and torch release the GIL)."""

    def __init__(self, out: Path, rank: int, interval: float) -> None:
        self.path = heartbeat_path(out, rank)
        self.rank = rank
        self.interval = interval
        self.beats = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"datagen-heartbeat-{rank}", daemon=True)

    def beat(self) -> None:
        self.beats += 1
        beat = {"rank": self.rank, "beat": self.beats, "pid": os.getpid(), "host": socket.gethostname()}
        try:
            mf.write_json(self.path, beat, fsync=False)  # liveness, not durability: no fsync every beat
        except UserError:
            pass  # a failed write; the next beat tries again (e.g. rank 0 clearing the folder under --overwrite)

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self.beat()

    def __enter__(self) -> Heartbeat:
        self.beat()
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._stop.set()
        self._thread.join()


def mark_failed(out: Path, rank: int, err: BaseException) -> None:
    """Tell rank 0 that this rank stopped with an error (it is waiting for this rank's shards)."""
    try:
        atomic_write_text(failed_path(out, rank), f"{type(err).__name__}: {err}\n")
    except UserError:
        pass  # rank 0 then learns it from the missing heartbeat


def _read_text(path: Path) -> str | None:
    try:
        return path.read_text()
    except OSError:
        return None


def wait_for_records(out: Path, plan: BuildPlan, known: Mapping[str, dict[str, Any]], timeout_s: float,
                     poll_s: float = 0.2) -> list[dict[str, Any]]:
    """Rank 0: the record of every planned shard (of every rank), in plan order, once all are complete.

    :class:`UserError` when a rank with missing shards failed, or sent no heartbeat for ``timeout_s``.
    """
    records: dict[str, dict[str, Any]] = dict(known)
    last_change: dict[int, tuple[str | None, float]] = {}  # rank -> (heartbeat text, when it last changed)
    while True:
        for shard in plan.shards:
            if shard.name not in records:
                rec = mf.shard_complete(out, shard.name)
                if rec is not None:
                    records[shard.name] = rec
        if len(records) == len(plan.shards):
            return [records[s.name] for s in plan.shards]
        now = time.monotonic()
        for rank in sorted({s.rank for s in plan.shards if s.name not in records}):
            marker = failed_path(out, rank)
            if marker.is_file():
                raise UserError(f"rank {rank} failed ({marker.read_text().strip()}); rerun the same command to resume")
            text = _read_text(heartbeat_path(out, rank))
            seen = last_change.get(rank)
            if seen is None or seen[0] != text:
                last_change[rank] = (text, now)
            elif now - seen[1] > timeout_s:
                raise UserError(f"rank {rank} sent no heartbeat for {timeout_s:g} s ({heartbeat_path(out, rank)}, "
                                f"ranks.timeout_s); rerun the same command to resume")
        time.sleep(poll_s)

