"""Per-pixel passes over a frame run strip by strip, so each strip stays in the core's cache from
the first pass to the last.

Each pass alone reads and writes a whole (S, S, 3) frame; at S = 1024 that is 3 MB, larger than the
1 MB L2 of the CPUs this runs on, so five passes in a row cost five trips to memory. Run a strip of
:data:`STRIP_ROWS` rows through all of them instead and each strip is read once and written once.
A pass only reads its own pixels (and its own rows of any full-frame field), so the result is the
same, bit for bit, as running the passes one after another on whole frames.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

# (strip, y0, y1) -> the strip after the pass (a new array or the same one); rows y0:y1 of the frame
PixelPass = Callable[[np.ndarray, int, int], np.ndarray]

STRIP_ROWS = 32  # a 1024-px row of uint8 RGB is 3 KiB: 96 KiB a strip, a few of them fit in L2


def run_in_strips(image: np.ndarray, passes: Sequence[PixelPass], rows: int = STRIP_ROWS) -> np.ndarray:
    """``image`` after every pass in order, as a new array (``image`` is not changed; no passes:
    a copy). Every pass must return an array of the strip's shape and ``image``'s dtype."""
    out = np.empty_like(image)
    height = image.shape[0]
    for y0 in range(0, height, rows):
        y1 = min(height, y0 + rows)
        strip = image[y0:y1]
        for step in passes:
            strip = step(strip, y0, y1)
        out[y0:y1] = strip
    return out
