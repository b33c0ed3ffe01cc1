"""Triplets/s of `datagen build` on the embedded default (procedural source, oracle removal,
template prompts, procedural outpaint) at ``canvas.size`` 1024, with 1 and 2 workers, and in the same
run the encode floor of one triplet: cv2-encoding its two 1024² JPEGs (q95) and one PNG mask.

    .venv/bin/python -m benchmarks.datagen_throughput [--num-sources 8] [--per-slot 4] [--workers 1 2] [--repeat 3]

Prints per-triplet times, the one-worker build's time per stage (each stage's function timed in
this process) next to the floor, ``ratio = floor / per-triplet time`` (target >= 0.25 with one
worker; each one-worker build is divided by the floor measured right before and after it, since a
VM's speed drifts by 1.5x within minutes) and the speed-up of 2 workers over 1 (target >= 1.5 on 2 cores), with the encode floor's
own 2-process speed-up as its ceiling. A warm-up build at the timed size fills the per-process
caches first (imports, the background's texture pool): the timed builds are the steady state of a
long build; the warm-up's own ms per triplet is the cold figure. Machine load is printed too: on a shared machine compare only
figures of the same run.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

import cv2
import numpy as np

DEFAULTS = Path(__file__).resolve().parents[1] / "datagen" / "defaults.yaml"
# the backends `auto` picks for the embedded default, named so the generative modules are not probed
EMBEDDED = ["source.backend=procedural", "removal.backend=oracle", "prompts.backend=template", "outpaint.backend=procedural"]


def encode_floor_ms(shard: Path, repeats: int) -> float:
    """Median ms to cv2-encode one triplet's start + end JPEG (q95) and slot-mask PNG (BGR ready)."""
    from slotnet.shardio import iter_tar_samples
    from slotnet.triplets import decode_triplet

    trip = decode_triplet(next(iter_tar_samples(shard)))
    start = cv2.cvtColor(trip.start, cv2.COLOR_RGB2BGR)
    end = cv2.cvtColor(trip.end, cv2.COLOR_RGB2BGR)
    mask = trip.slot_mask.view(np.uint8) * np.uint8(255)
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        cv2.imencode(".jpg", start, [cv2.IMWRITE_JPEG_QUALITY, 95])
        cv2.imencode(".jpg", end, [cv2.IMWRITE_JPEG_QUALITY, 95])
        cv2.imencode(".png", mask)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(times) * 1000, statistics.median(cpu) * 1000


def _encode_loop(args: tuple[str, int]) -> float:
    """Seconds to encode one triplet ``repeats`` times (in whatever process runs it)."""
    from slotnet.shardio import iter_tar_samples
    from slotnet.triplets import decode_triplet

    shard, repeats = args
    cv2.setNumThreads(1)
    trip = decode_triplet(next(iter_tar_samples(Path(shard))))
    start = cv2.cvtColor(trip.start, cv2.COLOR_RGB2BGR)
    end = cv2.cvtColor(trip.end, cv2.COLOR_RGB2BGR)
    mask = trip.slot_mask.view(np.uint8) * np.uint8(255)
    t0 = time.perf_counter()
    for _ in range(repeats):
        cv2.imencode(".jpg", start, [cv2.IMWRITE_JPEG_QUALITY, 95])
        cv2.imencode(".jpg", end, [cv2.IMWRITE_JPEG_QUALITY, 95])
        cv2.imencode(".png", mask)
    return time.perf_counter() - t0


def floor_scaling(shard: Path, repeats: int) -> float:
    """Speed-up of the encode floor itself with 2 processes vs 1 (the same work per process).

    Encoding is memory-bound: on a VM whose two cores share cache and memory bandwidth it does not
    scale 2x, and no pipeline of such work can scale better than this ceiling.
    """
    import multiprocessing

    one = min(_encode_loop((str(shard), repeats)) for _ in range(2))
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_encode_loop, [(str(shard), 2)] * 2)  # start-up and imports outside the timing
        t0 = time.perf_counter()
        pool.map(_encode_loop, [(str(shard), repeats)] * 2)
        two = time.perf_counter() - t0
    return 2 * one / two


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


# (module, attribute, label, depth): the functions a one-worker build is timed in, by wrapping them
# in this process; depth 1 runs inside the depth-0 step above it (their times are part of it)
STAGE_FUNCTIONS = (
    ("datagen.pipeline.stages", "SourceLoader.load", "source (render)", 0),
    ("datagen.pipeline.workers", "remove_slots", "removal", 0),
    ("datagen.pipeline.workers", "prepare_slot", "per-slot prep", 0),
    ("datagen.pipeline.workers", "place", "canvas placement (warps)", 0),
    ("datagen.pipeline.workers", "outpaint_backgrounds", "outpaint (background)", 0),
    ("datagen.canvas", "composite_pair", "composite START/END", 0),
    ("datagen.canvas", "apply_style", "style (all of it)", 0),
    ("datagen.canvas.style", "paste_clutter", "clutter", 1),
    ("datagen.canvas.style", "place_pick_object_in_start", "video-style START", 1),
    ("datagen.canvas.style", "scene_light", "scene light (fields)", 1),
    ("datagen.canvas.style", "light_pair", "scene light with defocus (whole frames)", 1),
    ("datagen.canvas.style", "apply_motion_blur", "motion blur", 1),
    ("datagen.canvas.style", "photometric_jitter", "camera jitter (+ per-pixel light, JPEG)", 1),
    ("datagen.canvas.jitter", "encode_jpeg_bgr", "camera JPEG encode", 1),
    ("datagen.pipeline.compose", "encode_triplet", "encode (masks; JPEGs when no jitter)", 0),
    ("datagen.shards", "ShardWriter.write", "shard write", 0),
)


@contextlib.contextmanager
def stage_timers() -> Iterator[dict[str, list[float]]]:
    """Wrap :data:`STAGE_FUNCTIONS` (restored on exit); yields label -> [wall s, CPU s] spent in it."""
    import importlib

    seconds: dict[str, list[float]] = {label: [0.0, 0.0] for _, _, label, _ in STAGE_FUNCTIONS}
    restore = []
    for module_name, attribute, label, _ in STAGE_FUNCTIONS:
        owner: Any = importlib.import_module(module_name)
        *path, name = attribute.split(".")
        for part in path:
            owner = getattr(owner, part)
        original = getattr(owner, name)

        def timed(*args: Any, _original: Any = original, _label: str = label, **kwargs: Any) -> Any:
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return _original(*args, **kwargs)
            finally:
                seconds[_label][0] += time.perf_counter() - t0
                seconds[_label][1] += time.process_time() - c0

        setattr(owner, name, timed)
        restore.append((owner, name, original))
    try:
        yield seconds
    finally:
        for owner, name, original in reversed(restore):
            setattr(owner, name, original)


def print_stages(seconds: Mapping[str, list[float]], run: "Run", floor_ms: float, floor_cpu_ms: float) -> None:
    """ms per triplet of each stage (wall and CPU), its share of the build and its ratio to the
    encode floor (CPU over the floor's CPU: the load-insensitive figure)."""
    n = max(1, run.triplets)
    print(f"per stage (workers=1, {run.triplets} triplets, {run.seconds / n * 1000:.1f} ms/triplet wall, "
          f"{run.cpu_s / n * 1000:.1f} CPU; floor {floor_ms:.2f} ms wall, {floor_cpu_ms:.2f} CPU):")
    print(f"  {'stage':40s} {'wall ms':>8s} {'CPU ms':>8s} {'share':>6s} {'CPU/floor':>9s}")
    accounted = [0.0, 0.0]
    for _, _, label, depth in STAGE_FUNCTIONS:
        wall, cpu = seconds[label]
        if depth == 0:
            accounted = [accounted[0] + wall, accounted[1] + cpu]
        print(f"  {'  ' * depth + label:40s} {wall / n * 1000:8.2f} {cpu / n * 1000:8.2f} {wall / run.seconds:6.1%} "
              f"{cpu / n * 1000 / floor_cpu_ms:9.2f}")
    wall, cpu = run.seconds - accounted[0], run.cpu_s - accounted[1]
    print(f"  {'the rest (planning, prompts, bookkeeping)':40s} {wall / n * 1000:8.2f} {cpu / n * 1000:8.2f} "
          f"{wall / run.seconds:6.1%} {cpu / n * 1000 / floor_cpu_ms:9.2f}")


@dataclass
class Run:
    """One timed build."""

    workers: int
    triplets: int
    seconds: float
    cpu_s: float  # main process + its children
    shard: Path
    stages: dict[str, list[float]] | None = None  # label -> [wall s, CPU s] (workers=1 only)
    main_cpu_s: float = 0.0  # the main process alone (with workers > 1 it builds beside its spawn processes)


def timed_build(args: argparse.Namespace, root: Path, workers: int) -> Run:
    from datagen.pipeline import build
    from slotnet.config import load_config

    out = root / f"w{workers}"
    shutil.rmtree(out, ignore_errors=True)
    cfg = load_config(DEFAULTS, None, [*EMBEDDED, f"canvas.size={args.size}", f"num_sources={args.num_sources}",
                                       f"per_slot={args.per_slot}", f"workers={workers}", "shards.max_samples=100000"])
    with stage_timers() if workers == 1 else contextlib.nullcontext({}) as seconds:
        t0, c0, k0 = time.perf_counter(), time.process_time(), children_cpu()
        result = build(cfg, [args.task], out, log=lambda m: None, progress=False, rank_world=(0, 1))
        wall = time.perf_counter() - t0
        main_cpu = time.process_time() - c0
        cpu = main_cpu + children_cpu() - k0
    assert result.manifest is not None  # rank 0 of a one-rank build
    return Run(workers, result.written, wall, cpu, out / result.manifest["shards"][0]["name"],
               dict(seconds) if workers == 1 else None, main_cpu)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="egg in egg carton")
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--num-sources", type=int, default=8)  # datagen/defaults.yaml's num_sources
    parser.add_argument("--per-slot", type=int, default=4)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--floor-repeats", type=int, default=30)
    parser.add_argument("--repeat", type=int, default=3, help="run each worker count this many times, interleaved; keep the fastest")
    parser.add_argument("--keep", type=Path, help="keep the outputs under this folder")
    return parser.parse_args()


def print_summary(best: Mapping[int, Run], floor: float, floor_cpu: float, floor_speedup: float) -> None:
    for workers, run in best.items():
        ms, cpu_ms = run.seconds / max(1, run.triplets) * 1000, run.cpu_s / max(1, run.triplets) * 1000
        print(f"ratio = floor / per-triplet time = {floor:.2f} / {ms:.1f} = {floor / ms:.3f}  (workers={workers}, wall)")
        print(f"        CPU-time ratio = {floor_cpu:.2f} / {cpu_ms:.1f} = {floor_cpu / cpu_ms:.3f}"
              f"  (workers={workers}; load-insensitive estimate)")
    if 1 in best and 2 in best:
        one, two = best[1], best[2]
        speedup = (one.seconds / one.triplets) / (two.seconds / two.triplets)
        print(f"speed-up 2 workers / 1 worker = {speedup:.2f}x (wall; needs 2 idle cores); "
              f"{speedup / floor_speedup:.2f} of the encode floor's own 2-process speed-up ({floor_speedup:.2f}x)")
        print(f"        CPU-time bound = {(one.cpu_s / one.triplets) / (two.cpu_s / two.triplets / 2):.2f}x "
              f"(1-worker CPU / half the 2-worker CPU: the speed-up 2 idle cores would give with perfect balance)")
        busiest = max(two.main_cpu_s, two.cpu_s - two.main_cpu_s)
        print(f"        2-worker CPU split: main process {two.main_cpu_s:.2f} s, spawn processes {two.cpu_s - two.main_cpu_s:.2f} s; "
              f"1-worker CPU / the busier side = {one.cpu_s / one.triplets / (busiest / two.triplets):.2f}x "
              f"(with one spawn process: the speed-up 2 idle cores would give, memory sharing aside)")


def main() -> int:
    from datagen.pipeline import build
    from slotnet.config import load_config

    args = parse_args()
    cv2.setNumThreads(1)
    root = Path(tempfile.mkdtemp(prefix="datagen_bench_")) if args.keep is None else args.keep
    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    best: dict[int, Run] = {}
    ratios: list[float] = []  # each one-worker build over the floor measured just before and after it
    floors: list[tuple[float, float]] = []  # (wall, CPU) ms of every floor measurement
    floor_speedup = float("nan")
    try:
        # warm-up at the timed size: imports, first-use costs and the background's cached texture pool
        # and patterns (one set per work size) are paid once per process, not per triplet
        warm = load_config(DEFAULTS, None, [*EMBEDDED, f"canvas.size={args.size}", "num_sources=4", "per_slot=4",
                                            "shards.max_samples=100000"])
        t0 = time.perf_counter()
        warm_result = build(warm, [args.task], root / "warmup", log=lambda m: None, progress=False, rank_world=(0, 1))
        assert warm_result.manifest is not None
        print(f"warm-up build ({warm_result.written} triplets, caches cold): "
              f"{(time.perf_counter() - t0) / max(1, warm_result.written) * 1000:.1f} ms/triplet")
        floor_shard = root / "warmup" / warm_result.manifest["shards"][0]["name"]
        # the encode floor drifts with the machine (a VM's speed changes by 1.5x within minutes):
        # measured right before and right after each one-worker build, and that build is divided by
        # the mean of the two
        floors.append(encode_floor_ms(floor_shard, args.floor_repeats))
        for workers in [w for _ in range(args.repeat) for w in args.workers]:
            run = timed_build(args, root, workers)
            n = max(1, run.triplets)
            ms = run.seconds / n * 1000
            note = ""
            if workers == 1:
                before = floors[-1]
                floors.append(encode_floor_ms(floor_shard, args.floor_repeats))
                bracket = (before[0] + floors[-1][0]) / 2
                ratios.append(bracket / ms)
                note = f"; floor before / after {before[0]:.2f} / {floors[-1][0]:.2f} ms: ratio {ratios[-1]:.3f}"
            print(f"workers={workers}: {run.triplets} triplets in {run.seconds:.2f} s = {run.triplets / run.seconds:.2f} triplets/s, "
                  f"{ms:.1f} ms/triplet wall; CPU {run.cpu_s / n * 1000:.1f} ms/triplet; "
                  f"load average {os.getloadavg()[0]:.2f}{note}")
            if workers in best and best[workers].seconds / best[workers].triplets <= run.seconds / n:
                continue
            best[workers] = run
        floor_speedup = floor_scaling(floor_shard, args.floor_repeats)
        print(f"encode floor, 2 processes / 1 process = {floor_speedup:.2f}x (the memory-bound ceiling of this machine)")
        floor = statistics.median(f[0] for f in floors)
        floor_cpu = statistics.median(f[1] for f in floors)
        print(f"encode floor (2 JPEG q95 + 1 PNG mask, {args.size}²), {len(floors)} measurements: "
              f"median {floor:.2f} ms wall, {floor_cpu:.2f} ms CPU per triplet "
              f"(range {min(f[0] for f in floors):.2f}-{max(f[0] for f in floors):.2f})")
        if 1 in best and best[1].stages is not None:
            print_stages(best[1].stages, best[1], floor, floor_cpu)
        print_summary(best, floor, floor_cpu, floor_speedup)
        if ratios:
            print(f"bracketed ratio (each one-worker build / the floor just before and after it): "
                  f"median {statistics.median(ratios):.3f} of {len(ratios)} ({', '.join(f'{r:.3f}' for r in ratios)})"
                  f"  <- the figure to read (target >= 0.25)")
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
