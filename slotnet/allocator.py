"""The process's allocator, set for frame-sized buffers.

Image pipelines make and drop many buffers of a few MB (a 1024² RGB frame is 3 MB). glibc's malloc
hands such a block back to the kernel when it is freed (above its mmap threshold) or trims the top
of its heap once the free space there passes the trim threshold, so every new frame costs a page
fault per 4 KiB touched: 768 faults for one frame, each slower than the pass that touched it. In
``datagen build`` at 1024² that was about a seventh of the CPU time (measured with
``benchmarks/datagen_throughput.py``). :func:`keep_freed_memory` makes the allocator keep freed
memory for the next buffer instead; the process's resident size then stays at its high-water mark.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import functools

M_TRIM_THRESHOLD = -1  # mallopt parameter numbers (glibc malloc.h)
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's largest (HEAP_MAX / 2 on 64-bit): blocks below it come from the heap
TRIM_THRESHOLD_BYTES = 256 << 20  # free heap top kept before it is returned to the kernel


@functools.lru_cache(maxsize=1)
def keep_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds (once per process; they also stop adapting): freed
    blocks under 32 MB stay in the heap and up to 256 MB of free heap top is kept. Returns whether
    they were set (False where the C library is not glibc: nothing changes there)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
