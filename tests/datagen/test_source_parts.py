"""A source built in parts (ranges of its slots) gives the samples of the whole source, rendered once
per process; removal batches keep a source whole."""
from __future__ import annotations

from pathlib import Path

import pytest

from datagen.pipeline.planning import SourceRef
from datagen.pipeline.stages import StageBackends
from datagen.pipeline.workers import SOURCE_PARTS, SourceWorker, _merged
from slotnet.config import load_config
from slotnet.errors import SampleError

DEFAULTS = Path(__file__).resolve().parents[2] / "datagen" / "defaults.yaml"
NAMES = {"source": "procedural", "removal": "oracle", "prompts": "template", "outpaint": "procedural"}
REF = SourceRef("egg in egg carton", "egg_in_egg_carton_0000", "train", "procedural")


def _worker(*overrides: str) -> SourceWorker:
    cfg = load_config(DEFAULTS, None, ["canvas.size=96", "per_slot=1", "num_sources=1", *overrides])
    return SourceWorker(cfg, StageBackends(cfg, NAMES))


def test_the_parts_of_a_source_are_the_whole_source_in_key_order(monkeypatch: pytest.MonkeyPatch) -> None:
    whole = _worker().process(REF, 0, 1)
    worker = _worker()
    assert worker.parts == SOURCE_PARTS == 2
    renders: list[str] = []
    load = worker.backends.sources.source.load
    monkeypatch.setattr(worker.backends.sources.source, "load", lambda *a: renders.append(a[1]) or load(*a))
    parts = [worker.process(REF, part, worker.parts) for part in range(worker.parts)]
    assert renders == [REF.source_id]  # the render is held for the next part
    assert all(p.samples for p in parts)  # the slots are shared out (the source has several)
    merged = _merged(REF, parts)
    keys = [s["__key__"] for s in merged.samples]
    assert keys == [s["__key__"] for s in whole.samples] and keys == sorted(keys)
    assert merged.samples == whole.samples and merged.skipped == whole.skipped


def test_a_missing_source_is_one_skip_record_whatever_the_parts(monkeypatch: pytest.MonkeyPatch) -> None:
    worker = _worker()
    ref = REF

    def fail(*args: object) -> None:
        raise SampleError("cannot render (test)")

    monkeypatch.setattr(worker.backends.sources.source, "load", fail)
    parts = [worker.process(ref, part, worker.parts) for part in range(worker.parts)]
    assert [len(p.skipped) for p in parts] == [1, 0] and parts[0].skipped[0]["stage"] == "source"


def test_batched_removal_keeps_each_source_in_one_unit() -> None:
    assert _worker("removal.batch_size=4").parts == 1


def test_a_started_pool_builds_even_one_source_and_a_resume_with_nothing_left_starts_none(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from datagen.pipeline import build, run

    started: list[int] = []
    start_pool = run.start_pool
    monkeypatch.setattr(run, "start_pool", lambda cfg, names, workers: started.append(workers) or start_pool(cfg, names, workers))
    backends = [f"{stage}.backend={name}" for stage, name in NAMES.items()]
    cfg = load_config(DEFAULTS, None, ["canvas.size=64", "per_slot=1", "num_sources=1", "workers=2", *backends])
    first = build(cfg, ["egg in egg carton"], tmp_path / "out", log=lambda m: None, progress=False, rank_world=(0, 1))
    assert first.written > 0 and started == [2]
    again = build(cfg, ["egg in egg carton"], tmp_path / "out", log=lambda m: None, progress=False, rank_world=(0, 1))
    assert again.written == 0 and again.kept_shards == first.written_shards and started == [2]  # no second pool


class _FakeFuture:
    """A pool job's future: started by the pool (``running``) or still queued (can be taken back)."""

    def __init__(self, value: list[str], running: bool) -> None:
        self.value, self.running, self.cancelled, self.polls = value, running, False, 0

    def cancel(self) -> bool:
        self.cancelled = not self.running
        return self.cancelled

    def done(self) -> bool:  # a started job is done at the second look
        self.polls += 1
        return self.running and self.polls > 1

    def result(self) -> list[str]:
        assert self.running, "waited for a job nobody builds"
        return self.value


def test_the_main_process_builds_the_jobs_the_pool_has_not_started_and_order_is_kept() -> None:
    from datagen.pipeline import workers

    class Here:
        parts = 1
        built: list[str] = []

        def process(self, ref: str, part: int, parts: int) -> str:
            self.built.append(ref)
            return f"{ref} here"

    jobs = [[(f"s{i}", 0)] for i in range(5)]
    futures = [_FakeFuture([f"s{i} pool"], running=i in (0, 3)) for i in range(5)]
    out = list(workers._job_results(Here(), jobs, futures))  # type: ignore[arg-type]
    assert out == ["s0 pool", "s1 here", "s2 here", "s3 pool", "s4 here"]  # plan order whoever built it
    # s1 is built while s0 is still being built by the pool; s4 while s3 is
    assert Here.built == ["s1", "s2", "s4"] and [f.cancelled for f in futures] == [False, True, True, False, True]


def test_a_pool_gets_whole_sources_but_the_last_ones_in_parts() -> None:
    from datagen.pipeline.workers import pool_jobs

    refs = [SourceRef("t", f"s{i}", "train", "procedural") for i in range(5)]
    jobs = pool_jobs(refs, 2, 2)
    assert jobs[:3] == [[(refs[i], 0), (refs[i], 1)] for i in range(3)]  # one render each
    assert jobs[3:] == [[(refs[3], 0)], [(refs[3], 1)], [(refs[4], 0)], [(refs[4], 1)]]  # spread: the workers end together
    assert [unit for job in jobs for unit in job] == [(ref, part) for ref in refs for part in range(2)]  # plan order
    assert pool_jobs(refs[:1], 2, 4) == [[(refs[0], 0)], [(refs[0], 1)]]
