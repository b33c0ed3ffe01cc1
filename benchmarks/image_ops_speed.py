"""Two of datagen's per-pixel operations against what they replaced, on the shapes datagen uses at the
1024² canvas: bilinear upsampling (``cv2.resize`` against ``slotnet.imageio.upsample_linear``, the same
grid through ``cv2.warpAffine``) and the uint8 alpha blend (``datagen.canvas.geometry.blend``'s 8-bit
fixed point against its float32 path).

    .venv/bin/python -m benchmarks.image_ops_speed [--repeat 50]

Prints ms per call for each (the median of ``--repeat`` calls, after other work has run in the process,
as in a build: a first large float32 allocation in a fresh process page-faults and reads 3-5x slower),
their ratio (measured in one run, interleaved, one OpenCV thread) and the largest difference in grey levels.
"""
from __future__ import annotations

import argparse
import functools
import statistics
import time
from typing import Callable

import cv2
import numpy as np

from slotnet.imageio import upsample_linear

# (what it is, the small array's shape, its dtype, the output side)
CASES = (
    ("background, 512² -> 1024²", (512, 512, 3), np.uint8, 1024),
    ("scene light gain, 256² grey -> 1024²", (256, 256), np.uint8, 1024),
    ("defocus at 1/4, 256² -> 1024²", (256, 256, 3), np.uint8, 1024),
    ("background light, 32² float -> 512²", (32, 32, 3), np.float32, 512),
)


def median_ms(fn: Callable[[], object], repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1000


def resize(small: np.ndarray, side: int) -> np.ndarray:
    return cv2.resize(small, (side, side), interpolation=cv2.INTER_LINEAR)


def warp(small: np.ndarray, side: int) -> np.ndarray:
    return upsample_linear(small, side, side)


def float_blend(foreground: np.ndarray, background: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``blend``'s float32 path on uint8 frames (what the uint8 blend was before its fixed-point path)."""
    diff = cv2.subtract(foreground, background, dtype=cv2.CV_32F)
    cv2.multiply(diff, cv2.merge([alpha, alpha, alpha]), dst=diff)
    return cv2.add(diff, background, dtype=cv2.CV_8U)


def blend_rows(rng: np.random.Generator, repeat: int) -> None:
    from datagen.canvas.geometry import blend

    for side in (256, 700):
        foreground, background = (rng.integers(0, 256, (side, side, 3), dtype=np.uint8) for _ in range(2))
        disc = np.zeros((side, side), np.uint8)
        cv2.circle(disc, (side // 2, side // 2), int(side * 0.43), 255, -1, cv2.LINE_AA)
        alpha = cv2.GaussianBlur(disc, (0, 0), 1.0).astype(np.float32) / 255.0  # an object's soft edge
        float_ms, fixed_ms = [], []
        for _ in range(3):
            float_ms.append(median_ms(functools.partial(float_blend, foreground, background, alpha), repeat))
            fixed_ms.append(median_ms(functools.partial(blend, foreground, background, alpha), repeat))
        difference = float(np.abs(blend(foreground, background, alpha).astype(np.int16)
                                  - float_blend(foreground, background, alpha)).max())
        f, x = statistics.median(float_ms), statistics.median(fixed_ms)
        print(f"{f'uint8 blend, {side}² region':40s} {f:10.3f} {x:9.3f} {f / x:12.2f} {difference:9.3g}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=50)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    print(f"{'case':40s} {'before ms':>10s} {'now ms':>9s} {'before/now':>12s} {'max diff':>9s}")
    for label, shape, dtype, side in CASES:
        noise = rng.random(shape).astype(np.float32)
        small = cv2.GaussianBlur(noise, (0, 0), 2.0)
        small = (small * 255).astype(np.uint8) if dtype == np.uint8 else small
        difference = float(np.abs(warp(small, side).astype(np.float64) - resize(small, side)).max())
        resize_ms, warp_ms = [], []
        for _ in range(3):  # interleaved, so a drift of the machine hits both
            resize_ms.append(median_ms(functools.partial(resize, small, side), args.repeat))
            warp_ms.append(median_ms(functools.partial(warp, small, side), args.repeat))
        r, w = statistics.median(resize_ms), statistics.median(warp_ms)
        print(f"{label:40s} {r:10.3f} {w:9.3f} {r / w:12.2f} {difference:9.3g}")
    blend_rows(rng, args.repeat)


if __name__ == "__main__":
    main()
