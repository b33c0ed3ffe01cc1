"""datagen.shared_arrays: an array the workers of one build would each compute from fixed seeds
is computed by the first one that needs it and read by the others; the same bytes either way."""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

from datagen import shared_arrays
from datagen.outpaint import procedural


@pytest.fixture
def shared(tmp_path: Path) -> Iterator[Path]:
    shared_arrays.share_through(tmp_path)
    yield tmp_path
    shared_arrays.share_through(None)


def _counting(value: float, calls: list[int]):  # -> Callable[[], np.ndarray]
    def compute() -> np.ndarray:
        calls.append(1)
        return np.full((4, 5, 3), value, np.float32)
    return compute


def test_without_a_folder_every_call_computes() -> None:
    calls: list[int] = []
    for _ in range(2):
        assert shared_arrays.shared_array("a", _counting(1.5, calls)).shape == (4, 5, 3)
    assert len(calls) == 2


def test_the_first_process_computes_and_the_next_reads_the_same_bytes(shared: Path) -> None:
    calls: list[int] = []
    first = shared_arrays.shared_array("a", _counting(1.5, calls))
    assert len(calls) == 1 and (shared / "a.npy").is_file()

    def fails() -> np.ndarray:
        raise AssertionError("computed again: the written copy was not read")
    again = shared_arrays.shared_array("a", fails)
    assert again.dtype == first.dtype and again.tobytes() == first.tobytes()
    shutil.rmtree(shared)  # the pool went away: computed, nothing written, no error
    assert shared_arrays.shared_array("b", _counting(2.0, calls)).shape == (4, 5, 3) and len(calls) == 2


def test_shared_textures_and_patterns_are_the_ones_a_single_process_draws(shared: Path) -> None:
    procedural._texture_tile.cache_clear()
    procedural._pattern.cache_clear()
    written = [procedural._texture_tile(64, 3), procedural._pattern("wood", 64, 1), procedural._pattern("checkered", 64, 2)]
    assert len(list(shared.glob("*.npy"))) == 3
    procedural._texture_tile.cache_clear()
    procedural._pattern.cache_clear()
    read = [procedural._texture_tile(64, 3), procedural._pattern("wood", 64, 1), procedural._pattern("checkered", 64, 2)]
    shared_arrays.share_through(None)
    procedural._texture_tile.cache_clear()
    procedural._pattern.cache_clear()
    drawn = [procedural._texture_tile(64, 3), procedural._pattern("wood", 64, 1), procedural._pattern("checkered", 64, 2)]
    procedural._texture_tile.cache_clear()
    procedural._pattern.cache_clear()
    for w, r, d in zip(written, read, drawn, strict=True):
        assert not r.flags.writeable and r.dtype == d.dtype and r.shape == d.shape
        assert w.tobytes() == r.tobytes() == d.tobytes()
