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
import threading
import weakref
from concurrent.futures import Future, ProcessPoolExecutor, wait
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


MAX_HELD_JOBS = 4  # jobs the main process may build ahead of the plan order (their results wait in memory)


class JobQueue:
    """The pool jobs handed out in plan order to whoever is free first: each spawn process of the
    pool (one job at a time, submitted by a feeder thread of this process when its last one is done:
    ProcessPoolExecutor would queue one more behind it, which nobody else could then take) and the
    main process (:meth:`claim`)."""

    def __init__(self, pool: Any, jobs: Sequence[Sequence[tuple[SourceRef, int]]]) -> None:
        self.pool, self.jobs = pool, jobs
        self._lock = threading.Lock()
        self._next = 0
        self._futures: dict[int, Future] = {}
        self._stopped = False
        # each spawn process's first job is handed out now, before the main process claims any
        firsts = [self.claim(submit=True) for _ in range(int(pool.children))]
        for first in firsts:
            threading.Thread(target=self._feed, args=(first,), daemon=True).start()

    def claim(self, submit: bool = False) -> int | None:
        """The next job nobody has (None: none left), for this process or, with ``submit``, sent to the pool."""
        with self._lock:
            if self._stopped or self._next >= len(self.jobs):
                return None
            index, self._next = self._next, self._next + 1
            if submit:
                try:
                    self._futures[index] = self.pool.submit(_work_units, self.jobs[index])
                except Exception as err:  # a broken or shut-down pool: the job's result is the error
                    self._futures[index] = failed = Future()
                    failed.set_exception(err)
            return index

    def future(self, index: int) -> Future | None:
        """The pool's future of job ``index`` (None: not the pool's, or not handed out yet)."""
        with self._lock:
            return self._futures.get(index)

    def _feed(self, index: int | None) -> None:
        """Submit a spawn process's jobs one at a time, from ``index`` on, until none is left."""
        while index is not None:
            future = self.future(index)
            assert future is not None
            wait([future])
            index = self.claim(submit=True)

    def stop(self) -> None:
        """Hand out nothing more (the feeders end after their current job)."""
        with self._lock:
            self._stopped = True


def _job_results(worker: SourceWorker, queue: JobQueue) -> Generator[SourceResult, None, None]:
    """The results of the queue's jobs in order. While the next job in order is still being built by
    a spawn process (or nobody has it yet), the main process builds the next job nobody has: no
    process waits while there is work left; at most :data:`MAX_HELD_JOBS` jobs built ahead of the
    order are held in memory."""
    held: dict[int, list[SourceResult]] = {}
    for i in range(len(queue.jobs)):
        while i not in held and not ((future := queue.future(i)) is not None and future.done()):
            if len(held) >= MAX_HELD_JOBS and queue.future(i) is not None:
                break  # this far ahead of a slow spawn process: wait for it rather than hold more results
            free = queue.claim()
            if free is None:
                break
            held[free] = _build_here(worker, queue.jobs[free])
        if i in held:
            yield from held.pop(i)
        else:
            future = queue.future(i)
            assert future is not None  # handed out to the pool (the main process claims in order)
            yield from future.result()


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
    queue = JobQueue(pool, pool_jobs(refs, worker.parts, pool.children + 1))
    try:
        share_through(pool.share_folder)  # what this process draws, the spawn processes read (and back)
        results = _job_results(worker, queue)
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
        queue.stop()
        if owned:  # a pool handed in is shut down by its owner (run.build)
            pool.shutdown(wait=finished, cancel_futures=not finished)
