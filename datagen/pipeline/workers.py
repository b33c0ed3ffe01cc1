"""All triplets of one source, and the pool of spawn processes that builds sources in parallel
with the main process (``workers`` - 1 of them: the main process is the last worker).

A source is built in ``SourceWorker.parts`` units (ranges of its slots) and loaded (rendered) once
per process that builds a part of it: a pool builds each source whole in one process, but for the
last few, whose parts are spread over the workers so that they finish together. Each slot's removal
runs once; each augmentation warps only its ROI. Bad items become skip records (counted in the manifest), never a failed build. Results come
back in plan order whatever ``workers`` is, so the bytes written do not depend on it.
"""
from __future__ import annotations

import multiprocessing
import shutil
import tempfile
import weakref
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, Generator, Mapping, Sequence

import cv2
import numpy as np

from datagen.canvas import CanvasSettings
from datagen.pipeline.compose import AlphaCanvas, check_source, finish_triplet, outpaint_backgrounds, place, prepare_slot, remove_slots
from datagen.pipeline.planning import SourceRef, source_seed
from datagen.pipeline.stages import StageBackends
from datagen.shared_arrays import share_through
from slotnet.allocator import keep_freed_memory
from slotnet.config import Config, to_config
from slotnet.errors import SampleError, UserError
from slotnet.seeding import derive_seed


@dataclass
class SourceResult:
    ref: SourceRef
    samples: list[dict[str, Any]] = field(default_factory=list)  # encoded webdataset samples, in key order
    skipped: list[dict[str, Any]] = field(default_factory=list)  # skip records (see skip_record)


def skip_record(ref: SourceRef, stage: str, reason: str | Exception, slot_id: int | None = None, aug: int | None = None,
                triplets: int = 1) -> dict[str, Any]:
    """One skipped item for the manifest: where, which stage, why, and how many triplets it cost."""
    return {"task": ref.task, "source_id": ref.source_id, "split": ref.split, "slot_id": slot_id,
            "aug_index": aug, "stage": stage, "reason": str(reason), "triplets": triplets}


def choose_slots(slots: Sequence[Any], limit: int | None, seed: int) -> list[Any]:
    """At most ``limit`` of ``slots`` (``slots_per_source``), a seeded choice kept in slot order; all when None."""
    if limit is None or len(slots) <= limit:
        return list(slots)
    keep = sorted(np.random.default_rng(seed).choice(len(slots), size=int(limit), replace=False).tolist())
    return [slots[i] for i in keep]


# each source is built as this many units (contiguous ranges of its slots), whatever ``workers`` is:
# sources of uneven size then balance across worker processes (a source is rendered once per
# process that builds a part of it; with one process, once). One unit when removal batches slots
# (removal.batch_size > 1): a batch holds the slots of one source.
SOURCE_PARTS = 2


class SourceWorker:
    """What one process does with one source: load it, remove each filled slot, then place,
    outpaint and composite ``per_slot`` augmentations of each slot."""

    def __init__(self, cfg: Config, backends: StageBackends) -> None:
        self.cfg = cfg
        self.backends = backends
        self.alpha_canvas = AlphaCanvas()
        # once per process and source backend, not per triplet (a mix entry may set its own canvas keys)
        self.canvases = {name: CanvasSettings.from_config(backends.source_config(name)) for name in backends.source_names}
        self.parts = 1 if int(cfg.removal.batch_size) > 1 else SOURCE_PARTS  # from the config alone

    def process(self, ref: SourceRef, part: int = 0, parts: int = 1) -> SourceResult:
        """Part ``part`` of ``parts`` of the source: its chosen slots cut into ``parts`` contiguous
        ranges (the parts of one source, in order, are the whole source). Source-level skips are
        recorded by part 0 only; the render is held for the source's next part (one per process)."""
        cfg, backends = self.cfg, self.backends
        names = dict(backends.names, source=ref.source)  # the sample json names the backend that made it
        settings = self.canvases[ref.source]
        out = SourceResult(ref)
        try:
            image = backends.loader(ref.source).load(ref.task, ref.source_id, source_seed(cfg, ref.task, ref.source_id),
                                          keep=part + 1 < parts)
            check_source(image)
        except SampleError as err:
            if part == 0:
                out.skipped.append(skip_record(ref, "source", err, triplets=0))
            return out
        if not image.slots:
            if part == 0:
                out.skipped.append(skip_record(ref, "source", "no filled slots", triplets=0))
            return out
        slots = choose_slots(sorted(image.slots, key=lambda s: s.slot_id), cfg.slots_per_source,
                             derive_seed(cfg.seed, "slots", ref.task, ref.source_id))
        share = -(-len(slots) // parts)
        slots = slots[part * share:(part + 1) * share]
        if not slots:
            return out
        prompt = backends.prompts.get(image.task, image.source_id, 0).prompt
        removed_slots = remove_slots(backends.removal, image, slots, prompt, cfg.seed, cfg.removal.batch_size)
        for slot, removed in zip(slots, removed_slots, strict=True):
            try:
                if isinstance(removed, SampleError):
                    raise removed
                work = prepare_slot(image, slot, removed, names["removal"])
            except SampleError as err:
                out.skipped.append(skip_record(ref, "removal", err, slot.slot_id, triplets=cfg.per_slot))
                continue
            # augmentations go through outpaint in groups of outpaint.batch_size (1: one at a time)
            group = max(1, int(cfg.outpaint.batch_size))
            for first in range(0, cfg.per_slot, group):
                placements = []
                for aug in range(first, min(first + group, cfg.per_slot)):
                    try:
                        placements.append(place(image, work, aug, backends.prompts, settings.placement, cfg.seed))
                    except SampleError as err:
                        out.skipped.append(skip_record(ref, "canvas", err, slot.slot_id, aug))
                if not placements:
                    continue
                try:
                    backgrounds = outpaint_backgrounds(backends.outpaint, names["outpaint"], placements, cfg.canvas.size,
                                                       self.alpha_canvas)
                except SampleError as err:
                    out.skipped.extend(skip_record(ref, "outpaint", err, slot.slot_id, p.aug) for p in placements)
                    continue
                for p, (background, info) in zip(placements, backgrounds, strict=True):
                    try:
                        out.samples.append(finish_triplet(
                            image, work, p, background, info, settings=settings, base_seed=cfg.seed,
                            granularity=cfg.prompts.granularity, jpeg_quality=cfg.shards.jpeg_quality, backend_names=names))
                    except SampleError as err:
                        out.skipped.append(skip_record(ref, "triplet", err, slot.slot_id, p.aug))
        return out


# ---------------------------------------------------------------------------------- worker processes

_WORKER: SourceWorker | None = None  # one per spawn process, made by _init_worker


def _init_worker(cfg_dict: dict, names: dict[str, str], share_folder: str) -> None:
    global _WORKER
    cv2.setNumThreads(1)  # one worker = one core; parallelism comes from `workers`
    keep_freed_memory()  # frame-sized buffers are reused, not page-faulted in again
    share_through(share_folder)  # the texture pool and patterns are drawn once for all workers
    cfg = to_config(cfg_dict)
    _WORKER = SourceWorker(cfg, StageBackends(cfg, names))


def _work_units(units: Sequence[tuple[SourceRef, int]]) -> list[SourceResult]:
    """The results of ``units`` in order, in this worker process (a whole source: one render)."""
    return [_work_unit(unit) for unit in units]


def pool_jobs(refs: Sequence[SourceRef], parts: int, workers: int) -> list[list[tuple[SourceRef, int]]]:
    """The units of ``refs`` grouped into pool tasks, in order: each source whole (rendered once),
    except the last ``workers`` sources, split into their parts so that the workers finish together."""
    split = max(0, len(refs) - workers)
    whole = [[(ref, part) for part in range(parts)] for ref in refs[:split]]
    return whole + [[(ref, part)] for ref in refs[split:] for part in range(parts)]


def _work_unit(unit: tuple[SourceRef, int]) -> SourceResult:
    if _WORKER is None:
        raise RuntimeError("datagen worker process was not initialised")
    return _WORKER.process(unit[0], unit[1], _WORKER.parts)


def _merged(ref: SourceRef, parts: Sequence[SourceResult]) -> SourceResult:
    """One source's result from its parts' (in part order: samples stay in key order)."""
    return SourceResult(ref, [s for p in parts for s in p.samples], [k for p in parts for k in p.skipped])


def _ready() -> None:
    """A no-op task: submitting one per worker spawns the workers (and runs their initializer) now."""


class BuildPool(ProcessPoolExecutor):
    """The spawn processes of a ``workers`` > 1 build (``workers`` - 1 of them: the main process is
    the last worker) and the folder they and the main process share arrays through."""

    def __init__(self, children: int, share_folder: str, initargs: tuple[Any, ...]) -> None:
        super().__init__(children, mp_context=multiprocessing.get_context("spawn"), initializer=_init_worker,
                         initargs=(*initargs, share_folder))
        self.children = children
        self.share_folder = share_folder


def start_pool(cfg: Config, names: Mapping[str, str], workers: int) -> BuildPool:
    """The ``workers`` - 1 spawn processes (>= 1) that build beside the main process, started at once:
    their imports and set-up overlap the main process's planning (its probe render) instead of
    following it."""
    share_folder = tempfile.mkdtemp(prefix="datagen-shared-")
    pool = BuildPool(max(1, workers - 1), share_folder, (cfg.to_dict(), dict(names)))
    weakref.finalize(pool, shutil.rmtree, share_folder, True)  # removed with the pool
    for _ in range(pool.children):
        pool.submit(_ready)
    return pool


def _build_here(worker: SourceWorker, job: Sequence[tuple[SourceRef, int]]) -> list[SourceResult]:
    """The results of one pool job, built in this (the main) process."""
    return [worker.process(ref, part, worker.parts) for ref, part in job]


def _job_results(worker: SourceWorker, jobs: Sequence[Sequence[tuple[SourceRef, int]]],
                 futures: Sequence[Future]) -> Generator[SourceResult, None, None]:
    """The results of ``jobs`` in order, the main process building beside the pool: a job nobody
    has started yet is taken back (cancelled) and built here; while the next job in order is still
    being built by a spawn process, the main process builds the first one after it that is still
    free. So no process waits while there is work left, and only what the main process built ahead
    of the order is held (about one job)."""
    held: dict[int, list[SourceResult]] = {}
    for i, future in enumerate(futures):
        if i not in held and future.cancel():
            held[i] = _build_here(worker, jobs[i])
        while i not in held and not future.done():
            free = next((j for j in range(i + 1, len(futures)) if j not in held and futures[j].cancel()), None)
            if free is None:
                break
            held[free] = _build_here(worker, jobs[free])
        yield from held.pop(i) if i in held else future.result()


def source_results(worker: SourceWorker, refs: Sequence[SourceRef], names: Mapping[str, str],
                   workers: int, pool: BuildPool | None = None) -> Generator[SourceResult, None, None]:
    """The result of each of ``refs``, in order: in this process, or in this process and the
    ``workers`` - 1 spawn processes of ``pool`` (already started by :func:`start_pool`; its owner
    shuts it down).

    A worker process that dies (killed, out of memory) is a one-line error naming the source, not a
    hang; the shards written before it stay, so a rerun resumes.
    """
    units = [(ref, part) for ref in refs for part in range(worker.parts)]
    if workers <= 1 or (pool is None and len(units) <= 1):  # a started pool builds even one source
        for ref in refs:
            yield _merged(ref, [worker.process(ref, part, worker.parts) for part in range(worker.parts)])
        return
    owned = pool is None
    if pool is None:
        pool = start_pool(worker.cfg, names, min(workers, len(units)))
    delivered = 0
    jobs = pool_jobs(refs, worker.parts, pool.children + 1)
    futures = [pool.submit(_work_units, job) for job in jobs]
    share_through(pool.share_folder)  # what this process draws, the spawn processes read (and back)
    try:
        results = _job_results(worker, jobs, futures)
        for ref in refs:
            try:
                parts = [next(results) for _ in range(worker.parts)]
            except BrokenProcessPool:
                raise UserError(f"a datagen worker process died while building source {ref.task}/{ref.source_id} "
                                f"(killed, or out of memory?); rerun the same command to resume") from None
            delivered += 1
            yield _merged(ref, parts)
    finally:
        share_through(None)
        # all delivered: join the workers; on an error (or an abandoned generator) do not wait for queued sources
        finished = delivered == len(refs)
        for future in futures:
            future.cancel()
        if owned:  # a pool handed in is shut down by its owner (run.build)
            pool.shutdown(wait=finished, cancel_futures=not finished)
