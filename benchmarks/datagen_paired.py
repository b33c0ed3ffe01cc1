"""Paired CPU time of two checkouts' ``datagen build`` in one sitting: on a shared machine the load
moves more between two runs than a change moves the code, so both run side by side.

    .venv/bin/python -m benchmarks.datagen_paired OLD_CHECKOUT NEW_CHECKOUT [--rounds 9] [--size 1024]

One long-lived process per checkout (its own ``PYTHONPATH``) builds the embedded default
(``benchmarks.datagen_throughput``'s config: 4 sources x 4 per slot, one worker) on command; the
two build in alternation, the order flipped every round. Prints CPU ms per triplet per round, the
first build of each process (its 512² texture and pattern caches cold, as in a default
``datagen_throughput`` run), the warm medians, the paired new / old ratios and the per-stage warm
medians (``datagen_throughput``'s stage timers, wrapped in each process).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

PYTHON = sys.executable


def serve(size: int) -> None:
    """The worker side: warm up, then build on each ``go`` line and answer ``ms n stages-json``."""
    import cv2

    from benchmarks.datagen_throughput import DEFAULTS, EMBEDDED, stage_timers
    from datagen.pipeline import build
    from slotnet.config import load_config

    cv2.setNumThreads(1)
    root = Path(tempfile.mkdtemp(prefix="datagen_paired_"))

    def run(side: int) -> tuple[float, int, dict[str, float]]:
        cfg = load_config(DEFAULTS, None, [*EMBEDDED, f"canvas.size={side}", "num_sources=4" if side == size else "num_sources=1",
                                           "per_slot=4", "workers=1", "shards.max_samples=100000"])
        out = root / "out"
        shutil.rmtree(out, ignore_errors=True)
        with stage_timers() as seconds:
            c0 = time.process_time()
            result = build(cfg, ["egg in egg carton"], out, log=lambda m: None, progress=False, rank_world=(0, 1))
            cpu = time.process_time() - c0
        n = max(1, result.written)
        return cpu / n * 1000, result.written, {label: v[1] / n * 1000 for label, v in seconds.items()}

    try:
        run(128)  # imports and first-use costs, as datagen_throughput's warm-up
        print("ready", flush=True)
        for _ in sys.stdin:
            ms, n, stages = run(size)
            print(f"{ms:.3f} {n} {json.dumps(stages, separators=(',', ':'))}", flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve:
        serve(args.size)
        return 0
    procs: dict[str, subprocess.Popen[str]] = {}
    for name, path in (("old", args.old.resolve()), ("new", args.new.resolve())):
        env = dict(os.environ, PYTHONPATH=str(path))
        # this file as a script (the old checkout need not have it); its imports come from ``path``
        procs[name] = subprocess.Popen([PYTHON, str(Path(__file__).resolve()), str(path), str(path), "--serve",
                                        "--size", str(args.size)], cwd=path, env=env, stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, text=True)
    for name, proc in procs.items():
        assert proc.stdin is not None and proc.stdout is not None
        if proc.stdout.readline().strip() != "ready":
            print(f"{name}: the build process did not start", file=sys.stderr)
            return 2
    cpu: dict[str, list[float]] = {"old": [], "new": []}
    stages: dict[str, list[dict[str, Any]]] = {"old": [], "new": []}
    for i in range(args.rounds):
        for name in (("old", "new") if i % 2 == 0 else ("new", "old")):
            proc = procs[name]
            assert proc.stdin is not None and proc.stdout is not None
            proc.stdin.write("go\n")
            proc.stdin.flush()
            ms, n, stage_json = proc.stdout.readline().split(" ", 2)
            cpu[name].append(float(ms))
            stages[name].append(json.loads(stage_json))
        print(f"round {i}: old {cpu['old'][-1]:.2f}  new {cpu['new'][-1]:.2f} CPU ms per triplet ({n} triplets; "
              f"load {os.getloadavg()[0]:.2f})", flush=True)
    for proc in procs.values():
        assert proc.stdin is not None
        proc.stdin.close()
        proc.wait()
    print(f"first build (caches cold): old {cpu['old'][0]:.2f}  new {cpu['new'][0]:.2f}")
    if args.rounds > 1:
        pairs = [b / a for a, b in zip(cpu["old"][1:], cpu["new"][1:], strict=True)]
        print(f"warm: old median {statistics.median(cpu['old'][1:]):.2f}  new median {statistics.median(cpu['new'][1:]):.2f}; "
              f"new / old paired median {statistics.median(pairs):.3f} [{min(pairs):.3f}, {max(pairs):.3f}]")
        for label in stages["old"][0]:
            old = statistics.median(s[label] for s in stages["old"][1:])
            new = statistics.median(s[label] for s in stages["new"][1:])
            print(f"  {label:42s} {old:6.2f} -> {new:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
