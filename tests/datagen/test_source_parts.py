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


def test_the_main_process_builds_beside_the_pool_and_the_order_is_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from datagen.pipeline import workers

    built_here: list[str] = []
    one_built_here = threading.Event()

    class Here:
        parts = 1

        def process(self, ref: str, part: int, parts: int) -> str:
            built_here.append(ref)
            one_built_here.set()
            return f"{ref} here"

    def in_the_pool(job: list[tuple[str, int]]) -> list[str]:
        assert one_built_here.wait(10)  # the pool's first job lasts until the main process has built one
        return [f"{ref} pool" for ref, _ in job]

    class Pool(ThreadPoolExecutor):  # stands in for the spawn processes: one of them
        children = 1

    monkeypatch.setattr(workers, "_work_units", in_the_pool)
    jobs = [[(f"s{i}", 0)] for i in range(6)]
    with Pool(1) as pool:
        out = list(workers._job_results(Here(), workers.JobQueue(pool, jobs)))  # type: ignore[arg-type]
    assert [o.split()[0] for o in out] == [f"s{i}" for i in range(6)]  # plan order, whoever built it
    assert out[0] == "s0 pool" and out[1] == "s1 here"  # s1 was built here while s0 was in the pool
    assert len(built_here) == sum(o.endswith("here") for o in out) and 0 < len(built_here) < 6  # each job once


def test_a_pool_gets_whole_sources_but_the_last_ones_in_parts() -> None:
    from datagen.pipeline.workers import pool_jobs

    refs = [SourceRef("t", f"s{i}", "train", "procedural") for i in range(5)]
    jobs = pool_jobs(refs, 2, 2)
    assert jobs[:3] == [[(refs[i], 0), (refs[i], 1)] for i in range(3)]  # one render each
    assert jobs[3:] == [[(refs[3], 0)], [(refs[3], 1)], [(refs[4], 0)], [(refs[4], 1)]]  # spread: the workers end together
    assert [unit for job in jobs for unit in job] == [(ref, part) for ref in refs for part in range(2)]  # plan order
    assert pool_jobs(refs[:1], 2, 4) == [[(refs[0], 0)], [(refs[0], 1)]]


def test_the_main_process_holds_at_most_max_held_jobs_ahead_of_a_slow_pool(monkeypatch: pytest.MonkeyPatch) -> None:
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    from datagen.pipeline import workers

    monkeypatch.setattr(workers, "MAX_HELD_JOBS", 2)
    built_here: list[str] = []
    seen_by_the_slow_job: list[int] = []
    lock = threading.Lock()

    class Here:
        parts = 1

        def process(self, ref: str, part: int, parts: int) -> str:
            with lock:
                built_here.append(ref)
            return f"{ref} here"

    def in_the_pool(job: list[tuple[str, int]]) -> list[str]:
        if job[0][0] == "s0":  # slow: the main process has ample time to run ahead
            time.sleep(0.5)
            with lock:
                seen_by_the_slow_job.append(len(built_here))
        return [f"{ref} pool" for ref, _ in job]

    class Pool(ThreadPoolExecutor):
        children = 1

    monkeypatch.setattr(workers, "_work_units", in_the_pool)
    jobs = [[(f"s{i}", 0)] for i in range(8)]
    with Pool(1) as pool:
        out = list(workers._job_results(Here(), workers.JobQueue(pool, jobs)))  # type: ignore[arg-type]
    assert [o.split()[0] for o in out] == [f"s{i}" for i in range(8)]
    assert seen_by_the_slow_job == [2]  # two built ahead while s0 was slow, then the main process waited
