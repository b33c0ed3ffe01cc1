"""Triplets/s of `datagen build` on the embedded default (procedural source, oracle removal,
template prompts, procedural outpaint) at ``canvas.size`` 1024, with 1 and 2 workers, and in the same
run the encode floor of one triplet: cv2-encoding its two 1024² JPEGs (q95) and one PNG mask.

    .venv/bin/python benchmarks/datagen_throughput.py [--num-sources 4] [--per-slot 4] [--workers 1 2]

Prints per-triplet times, ``ratio = floor / per-triplet time`` (target >= 0.25 with one worker) and
the speed-up of 2 workers over 1 (target >= 1.7 on 2 cores). Machine load is printed too: on a
shared machine compare only figures of the same run.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

# this checkout's packages before an installed copy (the project imports are inside the functions)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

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


def main() -> int:
    from datagen.pipeline import build
    from slotnet.config import load_config

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="egg in egg carton")
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--num-sources", type=int, default=4)
    parser.add_argument("--per-slot", type=int, default=4)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--floor-repeats", type=int, default=30)
    parser.add_argument("--repeat", type=int, default=1, help="run each worker count this many times, interleaved; keep the fastest")
    parser.add_argument("--keep", type=Path, help="keep the outputs under this folder")
    args = parser.parse_args()

    cv2.setNumThreads(1)
    root = Path(tempfile.mkdtemp(prefix="datagen_bench_")) if args.keep is None else args.keep
    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    per_triplet: dict[int, float] = {}
    cpu_per_triplet: dict[int, float] = {}
    floor = floor_cpu = None
    floor_speedup = float("nan")
    try:
        # warm-up: imports and first-use costs of every backend are paid once per process, not per triplet
        warm = load_config(DEFAULTS, None, [*EMBEDDED, "canvas.size=128", "num_sources=1", "per_slot=1"])
        build(warm, [args.task], root / "warmup", log=lambda m: None, progress=False, rank_world=(0, 1))
        for workers in [w for _ in range(args.repeat) for w in args.workers]:
            out = root / f"w{workers}"
            shutil.rmtree(out, ignore_errors=True)
            cfg = load_config(DEFAULTS, None, [*EMBEDDED, f"canvas.size={args.size}", f"num_sources={args.num_sources}",
                                               f"per_slot={args.per_slot}", f"workers={workers}", "shards.max_samples=100000"])
            t0, c0, k0 = time.perf_counter(), time.process_time(), children_cpu()
            result = build(cfg, [args.task], out, log=lambda m: None, progress=False, rank_world=(0, 1))
            seconds = time.perf_counter() - t0
            main_cpu, worker_cpu = time.process_time() - c0, children_cpu() - k0
            n = max(1, result.written)
            if workers in per_triplet and per_triplet[workers] <= seconds / n * 1000:
                print(f"workers={workers}: {seconds:.2f} s (slower repeat, not kept)")
                continue
            per_triplet[workers] = seconds / n * 1000
            cpu_per_triplet[workers] = (main_cpu + worker_cpu) / n * 1000
            print(f"workers={workers}: {result.written} triplets in {seconds:.2f} s = {result.written / seconds:.2f} triplets/s, "
                  f"{per_triplet[workers]:.1f} ms/triplet wall; CPU {cpu_per_triplet[workers]:.1f} ms/triplet "
                  f"(main {main_cpu / n * 1000:.1f}, workers {worker_cpu / n * 1000:.1f}); load average {os.getloadavg()[0]:.2f}")
            if floor is None:
                assert result.manifest is not None  # rank 0 of a one-rank build
                shard = out / result.manifest["shards"][0]["name"]
                floor, floor_cpu = encode_floor_ms(shard, args.floor_repeats)
                print(f"encode floor (2 JPEG q95 + 1 PNG mask, {args.size}²): {floor:.2f} ms wall, {floor_cpu:.2f} ms CPU per triplet")
                floor_speedup = floor_scaling(shard, args.floor_repeats)
                print(f"encode floor, 2 processes / 1 process = {floor_speedup:.2f}x (the memory-bound ceiling of this machine)")
        assert floor is not None and floor_cpu is not None
        for workers, ms in per_triplet.items():
            print(f"ratio = floor / per-triplet time = {floor:.2f} / {ms:.1f} = {floor / ms:.3f}  (workers={workers}, wall)")
            print(f"        CPU-time ratio = {floor_cpu:.2f} / {cpu_per_triplet[workers]:.1f} = {floor_cpu / cpu_per_triplet[workers]:.3f}"
                  f"  (workers={workers}; load-insensitive estimate)")
        if 1 in per_triplet and 2 in per_triplet:
            speedup = per_triplet[1] / per_triplet[2]
            print(f"speed-up 2 workers / 1 worker = {speedup:.2f}x (wall; needs 2 idle cores); "
                  f"{speedup / floor_speedup:.2f} of the encode floor's own 2-process speed-up ({floor_speedup:.2f}x)")
            print(f"        CPU-time bound = {cpu_per_triplet[1] / (cpu_per_triplet[2] / 2):.2f}x "
                  f"(1-worker CPU / half the 2-worker CPU: the speed-up 2 idle cores would give with perfect balance)")
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
