"""The 2-worker speed-up of `datagen build` that 2 idle cores would give, estimated from CPU times
measured in one process (for a machine too loaded to time 2 workers by the wall clock).

    .venv/bin/python -m benchmarks.datagen_balance [--num-sources 4] [--per-slot 4] [--size 1024]

Measures each unit's CPU time (a whole source, or one of its ``SOURCE_PARTS`` slot ranges), each
source's render, and a spawned worker's start-up (imports, backends) plus the first-use cache fill;
then schedules the units as ``pool.map`` hands them out (each to the worker that frees first; a
worker re-renders a source it does not hold). Memory-bandwidth sharing between the two processes is
not modelled: the encode floor's own 2-process speed-up (benchmarks.datagen_throughput) bounds it.
"""
from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import cv2

from benchmarks.datagen_throughput import DEFAULTS, EMBEDDED

NAMES = {"source": "procedural", "removal": "oracle", "prompts": "template", "outpaint": "procedural"}


def _cpu_now() -> float:
    return time.process_time()


def spawn_start_up_s(cfg_dict: dict) -> float:
    """CPU seconds of a spawned worker's imports and set-up (``_init_worker``)."""
    from datagen.pipeline.workers import _init_worker

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"), initializer=_init_worker,
                             initargs=(cfg_dict, NAMES, None)) as pool:
        return pool.submit(_cpu_now).result()


def makespan(jobs: list[list[tuple[object, float]]], render: dict, starts: list[float]) -> float:
    """Finish time of the busiest worker when ``jobs`` (lists of (ref, CPU s) units) are handed out
    in order, each to the worker that frees first; worker k starts at ``starts[k]``."""
    free, held = list(starts), [None] * len(starts)
    for job in jobs:
        k = free.index(min(free))
        for ref, cost in job:
            free[k] += cost + (render[ref] if held[k] != ref else 0.0)
            held[k] = ref
    return max(free)


def main() -> int:
    from datagen.pipeline.planning import make_plan, source_seed
    from datagen.pipeline.stages import StageBackends
    from datagen.pipeline.workers import SOURCE_PARTS, SourceWorker, pool_jobs
    from slotnet.config import load_config

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="egg in egg carton")
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--num-sources", type=int, default=4)
    parser.add_argument("--per-slot", type=int, default=4)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    cfg = load_config(DEFAULTS, None, [*EMBEDDED, f"canvas.size={args.size}", f"num_sources={args.num_sources}",
                                       f"per_slot={args.per_slot}", "shards.max_samples=100000"])
    start_up = spawn_start_up_s(cfg.to_dict())
    worker = SourceWorker(cfg, StageBackends(cfg, NAMES))
    refs = [r for s in make_plan(cfg, worker.backends, [args.task], 1).shards for r in s.sources]
    t0 = time.process_time()
    for ref in refs:
        worker.process(ref, 0, 1)
    cold = time.process_time() - t0
    render: dict = {}
    part_cost: dict = {}
    triplets = 0
    for ref in refs:
        seed = source_seed(cfg, ref.task, ref.source_id)
        t0 = time.process_time()
        worker.backends.sources.source.load(ref.task, ref.source_id, seed)
        render[ref] = time.process_time() - t0
        for part in range(SOURCE_PARTS):
            worker.backends.sources.load(ref.task, ref.source_id, seed, keep=True)  # held: the part's cost excludes it
            t0 = time.process_time()
            triplets += len(worker.process(ref, part, SOURCE_PARTS).samples)
            part_cost[ref, part] = time.process_time() - t0
    one = sum(render.values()) + sum(part_cost.values())
    warm_up = max(0.0, cold - one)
    print(f"{triplets} triplets from {len(refs)} sources; 1 worker {one:.2f} s CPU in steady state, render {sum(render.values()):.2f} s "
          f"of it; cache fill {warm_up:.2f} s per process; spawned worker start-up {start_up:.2f} s")
    jobs = [[(ref, part_cost[ref, part]) for ref, part in job] for job in pool_jobs(refs, SOURCE_PARTS, 2)]
    schemes = (("the main process + 1 spawn process (datagen's scheme)", [warm_up, start_up + warm_up]),
               ("2 spawn processes, the main process idle (before)", [start_up + warm_up] * 2))
    for name, starts in schemes:
        two = makespan(jobs, render, starts)
        print(f"{name}: 2 workers {two:.2f} s vs 1 worker {one + warm_up:.2f} s -> estimated speed-up {(one + warm_up) / two:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
