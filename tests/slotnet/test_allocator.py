"""slotnet.allocator: with the allocator set, a frame-sized buffer freed and made again is not
faulted in from the kernel a second time."""
from __future__ import annotations

import subprocess
import sys

import pytest

from slotnet.allocator import keep_freed_memory

_CHILD = """
import resource, sys
import numpy as np
from slotnet.allocator import keep_freed_memory
if sys.argv[1] == "set":
    assert keep_freed_memory()
faults = []
for _ in range(6):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    a = np.empty((1024, 1024, 3), np.uint8); a.fill(1)  # a 3 MB frame, every page touched
    b = np.empty((1024, 1024, 3), np.uint8); b.fill(2)
    del a, b
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(sum(faults[1:]))
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", _CHILD, mode], capture_output=True, text=True, check=True)
    return int(out.stdout.strip())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt: Linux only")
def test_freed_frames_are_reused_without_page_faults() -> None:
    assert keep_freed_memory() and keep_freed_memory()  # once per process, then cached
    plain, kept = _faults("plain"), _faults("set")
    assert plain > 1000  # glibc gives each 3 MB block back: ~768 faults per frame made
    assert kept < 0.05 * plain, (plain, kept)
