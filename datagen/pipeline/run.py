"""``build``: plan, keep the complete shards, write the pending ones of this rank, and (rank 0)
merge the manifest once every rank's shards are complete."""
from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import cv2

from datagen import manifest as mf
from datagen.pipeline.planning import ShardPlan, make_plan
from datagen.pipeline.ranks import Heartbeat, beat_interval, dist_env, failed_path, mark_failed, wait_for_records
from datagen.pipeline.stages import STAGES, BackendChoice, Log, StageBackends, resolve_backends, stderr_log, validate_config
from datagen.pipeline.workers import BuildPool, SourceWorker, source_results, start_pool
from datagen.shards import ShardWriter
from slotnet.allocator import keep_freed_memory
from slotnet.config import Config
from slotnet.errors import UserError
from slotnet.folder_lock import FolderLock
from slotnet.fsutil import remove_leftover_temporaries
from slotnet.progress import progress_bar

LOCK_PREFIX = ".datagen-rank"  # --out/.datagen-rank<R>.lock, held by the build process of rank R


@dataclass
class BuildResult:
    out: Path
    manifest: dict[str, Any] | None  # rank 0 only
    written: int  # triplets written by this process in this run
    kept_shards: int
    written_shards: int
    seconds: float
    rank: int
    world_size: int


def make_out_dir(out: Path) -> None:
    """``mkdir -p`` of ``--out``, with one-line errors naming the path that is in the way."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    existing = out.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UserError(f"--out {out}: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise UserError(f"--out {out}: folder {existing} is not writable")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"--out {out}: cannot create the folder ({err.strerror})") from None


def build(
    cfg: Config,
    tasks: Sequence[str],
    out: str | Path,
    overwrite: bool = False,
    log: Log = stderr_log,
    progress: bool = True,
    rank_world: tuple[int, int] | None = None,
) -> BuildResult:
    """Run (or resume) a build of ``tasks`` into ``out``. Returns what this process did."""
    t0 = time.perf_counter()
    validate_config(cfg)
    out = Path(out)
    rank, world = rank_world if rank_world is not None else dist_env()
    choices = resolve_backends(cfg)
    make_out_dir(out)
    # one process per rank and folder: a second build on the same --out stops here with one line
    with FolderLock(out / f"{LOCK_PREFIX}{rank}.lock", f"--out {out}", "datagen build"):
        if rank == 0:
            for stage in STAGES:
                log(choices[stage].reason)
        identity = mf.build_identity(cfg, list(tasks), world)
        timeout_s = float(cfg.ranks.timeout_s)
        mf.prepare_output(out, identity, {"tasks": list(tasks), "world_size": world}, overwrite, rank, log, timeout_s)
        failed_path(out, rank).unlink(missing_ok=True)
        try:
            # only rank 0 of a multi-rank build reads heartbeats
            with Heartbeat(out, rank, beat_interval(timeout_s)) if world > 1 else contextlib.nullcontext():
                return _build_rank(cfg, tasks, out, choices, identity, rank, world, log, progress, t0)
        except BaseException as err:
            if world > 1:  # tell rank 0, which is waiting for this rank's shards
                mark_failed(out, rank, err)
            raise


def _build_rank(cfg: Config, tasks: Sequence[str], out: Path, choices: dict[str, BackendChoice], identity: str,
                rank: int, world: int, log: Log, progress: bool, t0: float) -> BuildResult:
    """Plan, keep complete shards, write the pending ones of this rank; rank 0 merges the manifest."""
    previous_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # workers = cores: keeps one-process numbers honest and lets workers scale
    keep_freed_memory()  # frame-sized buffers are reused, not page-faulted in again
    pool, done = None, False
    try:
        backends = StageBackends(cfg, {k: v.name for k, v in choices.items()})
        worker = SourceWorker(cfg, backends)
        # a fresh build's worker processes start while this one plans (their start-up overlaps the
        # probe render); a resume's only once the plan shows work left, as many as it has units
        fresh = not mf.has_shard_records(out)
        pool = start_pool(cfg, backends.names, cfg.workers) if cfg.workers > 1 and fresh else None
        plan = make_plan(cfg, backends, tasks, world)
        pending, own_records = _keep_complete_shards(out, [s for s in plan.shards if s.rank == rank])
        kept = len(own_records)
        if kept and rank == 0:
            log(f"resuming: keeping {kept} complete shard(s) of rank {rank}, redoing {len(pending)}")
        units = sum(len(shard.sources) for shard in pending) * worker.parts
        if pool is None and cfg.workers > 1 and units > 1:
            pool = start_pool(cfg, backends.names, min(cfg.workers, units))
        written = _write_shards(worker, out, pending, cfg.workers, progress and rank == 0, own_records, pool)
        done = True
    finally:
        cv2.setNumThreads(previous_threads)
        if pool is not None:  # on an error, do not wait for the workers' queued sources
            pool.shutdown(wait=done, cancel_futures=not done)

    manifest = None
    if rank == 0:
        records = wait_for_records(out, plan, own_records, float(cfg.ranks.timeout_s))
        manifest = mf.build_manifest(
            cfg, identity, list(tasks), world,
            {k: {"name": v.name, "reason": v.reason} for k, v in choices.items()},
            plan.summary(), records,
        )
        mf.write_manifest(out, manifest)
    return BuildResult(out, manifest, written, kept, len(pending), time.perf_counter() - t0, rank, world)


def _keep_complete_shards(out: Path, mine: list[ShardPlan]) -> tuple[list[ShardPlan], dict[str, dict[str, Any]]]:
    """(shards to write, records of the complete ones kept). Anything else of these shards (a
    temporary left by a killed run, a shard that does not match its record) is deleted."""
    pending: list[ShardPlan] = []
    kept: dict[str, dict[str, Any]] = {}
    for shard in mine:
        remove_leftover_temporaries(out / shard.name)
        record = mf.shard_complete(out, shard.name)
        if record is not None:
            kept[shard.name] = record
            continue
        (out / shard.name).unlink(missing_ok=True)
        mf.record_path(out, shard.name).unlink(missing_ok=True)
        pending.append(shard)
    return pending, kept


def _write_shards(worker: SourceWorker, out: Path, pending: list[ShardPlan], workers: int, progress: bool,
                  records: dict[str, dict[str, Any]], pool: BuildPool | None = None) -> int:
    """Write the pending shards in plan order; their records are added to ``records``. Returns the
    number of triplets written."""
    refs = [ref for shard in pending for ref in shard.sources]
    if not refs:
        return 0
    bar = progress_bar(len(refs), "datagen", "source", enabled=progress)
    written = 0
    results = source_results(worker, refs, worker.backends.names, workers, pool)
    try:
        for shard in pending:
            skipped: list[dict[str, Any]] = []
            by_source: dict[str, int] = {}  # triplets of each source backend
            with ShardWriter(out / shard.name) as writer:
                for ref in shard.sources:
                    result = next(results)
                    if result.ref != ref:
                        raise RuntimeError(f"datagen: result of {result.ref} arrived in place of {ref}")
                    for sample in result.samples:
                        writer.write(sample)
                    by_source[ref.source] = by_source.get(ref.source, 0) + len(result.samples)
                    skipped.extend(result.skipped)
                    bar.update(1)
                    bar.set_postfix(triplets=written + writer.count, refresh=False)
                info = writer.finish()
                record = {"name": shard.name, "split": shard.split, "rank": shard.rank, "index": shard.index,
                          "count": info.count, "sha256": info.sha256, "bytes": info.bytes,
                          "sources": [f"{r.task}/{r.source_id}" for r in shard.sources],
                          "source_backends": [r.source for r in shard.sources], "triplets_by_source": by_source,
                          "skipped": skipped}
                # the record first, then the shard's final name (the end of the block): a *.tar in
                # the folder always has its record, so a run killed at any moment resumes it
                mf.write_json(mf.record_path(out, shard.name), record)
            written += info.count
            records[shard.name] = record
    finally:
        results.close()
        bar.close()
    return written
