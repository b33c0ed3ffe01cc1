"""Bilinear upsampling: ``cv2.resize`` against ``slotnet.imageio.upsample_linear`` (the same grid through
``cv2.warpAffine``), on the shapes datagen upsamples at the 1024² canvas.

    .venv/bin/python -m benchmarks.resample_speed [--repeat 50]

Prints ms per call for each, their ratio (measured in one run, interleaved, one OpenCV thread) and the
largest difference in grey levels.
"""
from __future__ import annotations

import argparse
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


def median_ms(fn: Callable[[np.ndarray, int], object], small: np.ndarray, side: int, repeat: int) -> float:
    fn(small, side)
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn(small, side)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1000


def resize(small: np.ndarray, side: int) -> np.ndarray:
    return cv2.resize(small, (side, side), interpolation=cv2.INTER_LINEAR)


def warp(small: np.ndarray, side: int) -> np.ndarray:
    return upsample_linear(small, side, side)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=50)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    print(f"{'case':40s} {'resize ms':>10s} {'warp ms':>9s} {'resize/warp':>12s} {'max diff':>9s}")
    for label, shape, dtype, side in CASES:
        noise = rng.random(shape).astype(np.float32)
        small = cv2.GaussianBlur(noise, (0, 0), 2.0)
        small = (small * 255).astype(np.uint8) if dtype == np.uint8 else small
        difference = float(np.abs(warp(small, side).astype(np.float64) - resize(small, side)).max())
        resize_ms, warp_ms = [], []
        for _ in range(3):  # interleaved, so a drift of the machine hits both
            resize_ms.append(median_ms(resize, small, side, args.repeat))
            warp_ms.append(median_ms(warp, small, side, args.repeat))
        r, w = statistics.median(resize_ms), statistics.median(warp_ms)
        print(f"{label:40s} {r:10.3f} {w:9.3f} {r / w:12.2f} {difference:9.3g}")


if __name__ == "__main__":
    main()
