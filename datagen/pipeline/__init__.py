"""The build pipeline: source -> removal -> prompt -> canvas -> outpaint -> shard, one way.

Work is planned before anything runs, from the config alone (:mod:`datagen.pipeline.planning`):

* **units**: (task, source_id, slot_id, aug_index); each derives its seed with
  :func:`slotnet.seeding.derive_seed`, so the output never depends on execution order;
* **splits**: by source id, per task (``splits.val`` / ``splits.test`` fractions of the sources,
  rounded), from a hash of (task, source_id) only, so a source is never in two splits;
* **shards**: each shard owns a fixed list of sources (greedy packing to about
  ``shards.max_samples`` triplets, estimated from one probe render per task); every triplet of a
  source goes into that source's shard. Shard j of a split goes to rank ``j % world_size`` with name
  ``{split}-{rank:03d}-{j // world_size:06d}.tar``. Fixed shard contents make resume exact and
  ranks disjoint.

Modules, in the order data flows:

* :mod:`~datagen.pipeline.stages`: which backend each stage uses, config checks, the lazily
  created backend objects of one process;
* :mod:`~datagen.pipeline.planning`: splits, shards, ranks;
* :mod:`~datagen.pipeline.compose`: one slot's removal, one augmentation's placement, background
  and composited sample;
* :mod:`~datagen.pipeline.workers`: all triplets of one source, and the spawn pool (``workers`` > 1;
  the main process writes the shards in plan order, so the bytes do not depend on ``workers``);
* :mod:`~datagen.pipeline.ranks`: RANK/WORLD_SIZE, heartbeats, rank 0 waiting for the others;
* :mod:`~datagen.pipeline.run`: :func:`build` itself (resume, shard writing, the manifest).
"""
from __future__ import annotations

from datagen.pipeline.planning import assign_splits, make_plan, source_seed
from datagen.pipeline.ranks import dist_env
from datagen.pipeline.run import BuildResult, build
from datagen.pipeline.stages import REGISTRIES, STAGES, resolve_backends, source_context, stderr_log, validate_config

__all__ = ["REGISTRIES", "STAGES", "BuildResult", "assign_splits", "build", "dist_env", "make_plan", "resolve_backends",
           "source_context", "source_seed", "stderr_log", "validate_config"]
