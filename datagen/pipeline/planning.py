"""Planning: from the config alone, before anything runs, which sources go to which split, shard
and rank. Fixed shard contents make resume exact and ranks disjoint."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from datagen.pipeline.compose import sample_key
from datagen.pipeline.stages import SourceLoader, StageBackends
from datagen.shards import shard_name
from datagen.stage_types import IndexedSource
from slotnet.config import Config
from slotnet.errors import SampleError, UserError
from slotnet.seeding import derive_fraction, derive_seed
from slotnet.triplets import SPLITS


@dataclass(frozen=True)
class SourceRef:
    task: str
    source_id: str
    split: str
    source: str  # the backend that makes it (one of ``source.mix``, or the build's one)


@dataclass
class ShardPlan:
    name: str
    split: str
    rank: int
    index: int
    sources: list[SourceRef]


@dataclass
class BuildPlan:
    tasks: list[str]
    world_size: int
    shards: list[ShardPlan]
    slots_estimate: dict[str, int]
    split_sources: dict[str, int]

    def summary(self) -> dict[str, Any]:
        return {
            "shards": len(self.shards),
            "sources_per_split": dict(self.split_sources),
            "slots_estimate": dict(self.slots_estimate),
        }


def assign_splits(task: str, source_ids: Sequence[str], val: float, test: float) -> dict[str, str]:
    """source_id -> split. Sources ordered by a hash of (task, source_id) (seed-independent, so a
    photo keeps its split across seeds); the first round(n*test) go to test, the next round(n*val) to val."""
    ordered = sorted(source_ids, key=lambda sid: (derive_fraction(0, "split", task, sid), sid))
    n = len(ordered)
    n_test = int(math.floor(n * test + 0.5))
    n_val = int(math.floor(n * val + 0.5))
    if n_test + n_val >= n and n > 0:  # never leave train empty because of rounding
        n_val = max(0, n - 1 - n_test)
    out = {}
    for i, sid in enumerate(ordered):
        out[sid] = "test" if i < n_test else ("val" if i < n_test + n_val else "train")
    return out


def source_seed(cfg: Config, task: str, source_id: str) -> int:
    return derive_seed(cfg.seed, "source", task, source_id)


def probe_slots(sources: SourceLoader, cfg: Config, task: str, source_ids: Sequence[str]) -> int:
    """Filled slots of the first loadable source (1 if none loads): the shard-packing estimate."""
    for sid in list(source_ids)[:3]:
        try:
            return max(1, len(sources.load(task, sid, source_seed(cfg, task, sid), keep=True).slots))
        except SampleError:
            continue
    return 1


def check_source_ids(source_name: str, task: str, ids: Sequence[str]) -> None:
    """Source ids are non-empty, dot-free (they prefix webdataset keys) and give distinct keys."""
    stems: dict[str, str] = {}
    for sid in ids:
        if "." in sid or not sid:
            raise UserError(f"source {source_name}: source id {sid!r} of task {task!r} must be non-empty without dots")
        stem = sample_key(task, sid, 0, 0)
        if stem in stems:
            raise UserError(f"source {source_name}: source ids {stems[stem]!r} and {sid!r} of task {task!r} give the same sample keys")
        stems[stem] = sid


def task_sources(backends: StageBackends, cfg: Config, task: str) -> list[tuple[str, str]]:
    """(backend, source id) of each source of ``task``: the single source's ids sorted, or item ``i`` of a
    mix from the backend :meth:`SourceMix.assign` gives it, in item order."""
    mix = backends.mix
    if mix is None:
        name = backends.source_names[0]
        return [(name, sid) for sid in sorted(backends.loader(name).source_ids(task))]
    out = []
    for index, name in enumerate(mix.assign(int(cfg.seed), task, int(cfg.num_sources))):
        source = backends.loader(name).source
        if not isinstance(source, IndexedSource):
            raise UserError(f"config: source.mix: backend {name} has no numbered items (source_id(task, index))")
        out.append((name, source.source_id(task, index)))
    return out


def make_plan(cfg: Config, backends: StageBackends, tasks: Sequence[str], world_size: int) -> BuildPlan:
    """Splits by source, then greedy packing of each split's sources into shards of about
    ``shards.max_samples`` triplets (estimated from one probe render per task and source backend);
    shard j of a split goes to rank ``j % world_size``."""
    by_split: dict[str, list[tuple[SourceRef, int]]] = {s: [] for s in SPLITS}
    estimates: dict[str, int] = {}
    for task in tasks:
        items = task_sources(backends, cfg, task)
        check_source_ids(backends.names["source"], task, [sid for _, sid in items])
        per_backend = {name: [sid for n, sid in items if n == name] for name in backends.source_names}
        probes = {name: probe_slots(backends.loader(name), cfg, task, ids) if ids else 0 for name, ids in per_backend.items()}
        estimates[task] = sum(probes[name] * len(ids) for name, ids in per_backend.items()) // max(1, len(items))
        splits = assign_splits(task, [sid for _, sid in items], cfg.splits.val, cfg.splits.test)
        for name, sid in items:
            slots = probes[name] if cfg.slots_per_source is None else min(probes[name], int(cfg.slots_per_source))
            by_split[splits[sid]].append((SourceRef(task, sid, splits[sid], name), slots * cfg.per_slot))
    shards: list[ShardPlan] = []
    for split in SPLITS:
        groups: list[list[SourceRef]] = []
        filled = 0
        for ref, expected in by_split[split]:
            if not groups or (filled + expected > cfg.shards.max_samples and groups[-1]):
                groups.append([])
                filled = 0
            groups[-1].append(ref)
            filled += expected
        for j, group in enumerate(groups):
            rank, index = j % world_size, j // world_size
            shards.append(ShardPlan(shard_name(split, rank, index), split, rank, index, group))
    return BuildPlan(list(tasks), world_size, shards, estimates, {s: len(v) for s, v in by_split.items()})
