"""Speed of the procedural renderer and the procedural outpainter, as ratios to a fixed floor.

    .venv/bin/python -m benchmarks.render_speed [--size 384] [--canvas 1024] [--seeds 2]

The machine this project runs on is shared and noisy, so each figure is also given as a multiple of
the cv2 JPEG (q95) encode of one natural-looking canvas-sized image measured in the same run (about
2.7 ms at 1024² on an unloaded core of the 2-core reference machine); "~ms unloaded" rescales by that.
"""
from __future__ import annotations

import argparse
import time
from typing import Callable

import cv2
import numpy as np

from datagen.outpaint.procedural import ProceduralOutpaint
from datagen.prompts.template import TemplatePrompts
from datagen.render import render_task
from datagen.tasks import all_tasks

JPEG_1024_UNLOADED_MS = 2.7  # docs: /work/shared/STACK_FACTS.md, "JPEG 1024² encode (cv2, q95)"


def _best_ms(fn: Callable[[int], object], repeat: int = 5, number: int = 5) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for i in range(number):
            fn(i)
        best = min(best, (time.perf_counter() - start) / number * 1000)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=384, help="render long side (source.size)")
    parser.add_argument("--canvas", type=int, default=1024, help="outpaint canvas side (canvas.size)")
    parser.add_argument("--seeds", type=int, default=2, help="renders per task")
    args = parser.parse_args()
    cv2.setNumThreads(1)

    outpaint = ProceduralOutpaint({})
    prompts = TemplatePrompts({})
    size = args.canvas
    natural, _ = outpaint.outpaint(np.zeros((size, size, 3), np.uint8), np.zeros((size, size), np.float32),
                                   {"background": "a warm wooden table, a coffee mug", "style": ""}, 0)
    jpeg_ms = _best_ms(lambda i: cv2.imencode(".jpg", natural, [cv2.IMWRITE_JPEG_QUALITY, 95]))
    scale = JPEG_1024_UNLOADED_MS / jpeg_ms * (size / 1024) ** 2

    tasks = all_tasks()
    render_task(tasks[0], args.size, 0)  # imports, caches
    per_family: dict[str, list[float]] = {}
    for index, spec in enumerate(tasks):
        for seed in range(args.seeds):
            start = time.perf_counter()
            render_task(spec, args.size, 1000 * index + seed)
            per_family.setdefault(spec.family, []).append((time.perf_counter() - start) * 1000)
    every = [t for times in per_family.values() for t in times]

    canvas = np.zeros((size, size, 3), np.uint8)
    alpha = np.zeros((size, size), np.float32)
    alpha[size // 4: size // 2, size // 4: size // 2] = 1.0
    prompt_dicts = [prompts.generate(t.name, i).prompt for i, t in enumerate(tasks[:12])]
    for i, prompt in enumerate(prompt_dicts):  # fill the pattern caches
        outpaint.outpaint(canvas, alpha, prompt, i)
    outpaint_ms = _best_ms(lambda i: outpaint.outpaint(canvas, alpha, prompt_dicts[i % len(prompt_dicts)], i), number=12)

    print(f"floor: JPEG q95 encode of a {size}² image = {jpeg_ms:.2f} ms here")
    print(f"render {args.size}px: mean {np.mean(every):.1f} ms = {np.mean(every) / jpeg_ms:.1f} floors "
          f"(~{np.mean(every) * scale:.0f} ms unloaded), max {np.max(every):.1f} ms over {len(every)} renders")
    for family, times in sorted(per_family.items()):
        print(f"  {family:12s} mean {np.mean(times):6.1f} ms  (~{np.mean(times) * scale:4.0f} ms unloaded)")
    print(f"outpaint {size}²: {outpaint_ms:.2f} ms = {outpaint_ms / jpeg_ms:.2f} floors (~{outpaint_ms * scale:.1f} ms unloaded)")


if __name__ == "__main__":
    main()
