"""``source.mix``: one build from several sources, each item of a task drawn from one of them by weight.

    source:
      mix:
        - {backend: procedural, weight: 0.85}
        - {backend: scene3d, weight: 0.15, scene3d_fill: [0.3, 0.9], canvas: {scale: [1.0, 1.0], fill: null}}

A task has ``num_sources`` items. Item ``i`` is made by exactly one entry and gets that backend's source
id for ``i`` (``{slug}_{i:04d}`` procedural, ``{slug}_3d_{i:04d}`` scene3d), so its seeds are those
of a single-backend build. Each entry gets ``round(num_sources * weight / sum of weights)`` items of every
task (largest remainders, ties to the earlier entry); which ones comes from a hash of (seed, task, i). The
assignment is a function of the config alone: the same for any ``workers`` and on every rank.

An entry may override keys of the ``source`` section (``scene3d_fill``, ``size``, ...) and, under
``canvas``, keys of the ``canvas`` section (all but ``canvas.size``) for its items only: a camera frame
(scene3d) wants the canvas to take it as it is (scale 1, no rotation, no video-style pasting), an
object-centric render wants a placement on a table.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from datagen.canvas import CanvasSettings
from datagen.defaults import config_section
from datagen.render.randomize import RenderRandomization
from datagen.sources import SOURCES
from slotnet.config import Config, to_config
from slotnet.errors import UserError
from slotnet.sections import build_section, setting
from slotnet.seeding import derive_fraction

# backends whose source ids are numbered items of a task (``source_id(task, index)``); the photo source
# has a fixed image list and cannot be drawn by weight
MIXABLE = ("procedural", "scene3d")
ENTRY_KEYS = ("backend", "weight")
NOT_OVERRIDABLE_SOURCE = ("backend", "mix", "mix_entry", "coco", "images")
NOT_OVERRIDABLE_CANVAS = ("size",)  # one canvas size per build: the outpainted backgrounds and the shards share it


@dataclass(frozen=True)
class MixEntry:
    """The two keys of a ``source.mix`` entry over ``source.mix_entry`` (its other keys override the build's own)."""

    backend: str = setting(choices=MIXABLE)
    weight: float = setting(lo=0.0, lo_open=True)


@dataclass(frozen=True)
class MixedSource:
    """One entry of the mix: its backend, weight, and the config its items are made with."""

    backend: str
    weight: float
    cfg: Config  # the build's config with the entry's source.* and canvas.* overrides


@dataclass(frozen=True)
class SourceMix:
    entries: tuple[MixedSource, ...]

    @property
    def names(self) -> list[str]:
        return [e.backend for e in self.entries]

    def entry(self, backend: str) -> MixedSource:
        for e in self.entries:
            if e.backend == backend:
                return e
        raise KeyError(backend)

    def quotas(self, n: int) -> list[int]:
        """Items of each entry among ``n`` (largest remainders of ``n * weight / total``; ties: earlier entry)."""
        total = sum(e.weight for e in self.entries)
        exact = [n * e.weight / total for e in self.entries]
        counts = [math.floor(x) for x in exact]
        order = sorted(range(len(exact)), key=lambda k: (-(exact[k] - counts[k]), k))
        for k in order[:n - sum(counts)]:
            counts[k] += 1
        return counts

    def assign(self, seed: int, task: str, n: int) -> list[str]:
        """The backend of each item ``0 .. n - 1`` of ``task``: items ordered by a hash of (seed, task, i),
        the first quota to the first entry, the next to the second, ..."""
        ranked = sorted(range(n), key=lambda i: (derive_fraction(seed, "source_mix", task, i), i))
        backend_of = [""] * n
        first = 0
        for entry, count in zip(self.entries, self.quotas(n), strict=True):
            for i in ranked[first:first + count]:
                backend_of[i] = entry.backend
            first += count
        return backend_of

    def summary(self) -> list[dict[str, Any]]:
        return [{"backend": e.backend, "weight": e.weight} for e in self.entries]


def _entry_config(cfg: Config, raw: Mapping[str, Any], where: str) -> Config:
    """``cfg`` with the entry's overrides of ``source.*`` and ``canvas.*`` (unknown keys: one line naming them)."""
    source_keys = set(config_section(cfg, "source")) - set(NOT_OVERRIDABLE_SOURCE)
    canvas_keys = set(config_section(cfg, "canvas")) - set(NOT_OVERRIDABLE_CANVAS)
    data = copy.deepcopy(cfg.to_dict())
    for key, value in raw.items():
        if key in ENTRY_KEYS:
            continue
        if key == "canvas":
            if not isinstance(value, Mapping):
                raise UserError(f"config: {where}.canvas must be a mapping of canvas keys, got {value!r}")
            for ckey, cvalue in value.items():
                if ckey not in canvas_keys:
                    raise UserError(f"config: {where}.canvas.{ckey} is not a canvas key an entry may set "
                                    f"(one of {', '.join(sorted(canvas_keys))})")
                data["canvas"][ckey] = copy.deepcopy(cvalue)
            continue
        if key not in source_keys:
            raise UserError(f"config: {where}.{key} is not a key of a mix entry (backend, weight, canvas, or a "
                            f"source key: {', '.join(sorted(source_keys))})")
        data["source"][key] = copy.deepcopy(value)
    data["source"]["backend"] = raw["backend"]
    data["source"]["mix"] = None
    return to_config(data)


def _check_entry_config(entry_cfg: Config, where: str) -> None:
    """The stage checks of the source and canvas keys, on the entry's config; errors name the entry."""
    # imported here: the 3-D renderer's modules are ~0.1 s of every datagen process's start-up, and
    # only a build with a source.mix checks its keys here
    from datagen.sources.scene3d import Scene3DFraming

    try:
        CanvasSettings.from_config(entry_cfg)
        RenderRandomization.from_config(entry_cfg)
        Scene3DFraming.from_config(entry_cfg)
    except UserError as err:
        detail = str(err).removeprefix("config: ")
        raise UserError(f"config: {where} ({entry_cfg.source.backend}): {detail}") from None


def parse_mix(cfg: Config) -> SourceMix | None:
    """``source.mix`` checked and resolved; None when it is null (the single ``source.backend``)."""
    raw_entries = cfg.source.mix
    if raw_entries is None:
        return None
    if not isinstance(raw_entries, Sequence) or isinstance(raw_entries, str) or not raw_entries:
        raise UserError(f"config: source.mix must be a non-empty list of {{backend, weight}} entries or null, got {raw_entries!r}")
    if cfg.source.backend != "auto":
        raise UserError(f"config: source.backend must be auto when source.mix is set (got {cfg.source.backend!r}): "
                        "the mix names each backend")
    entries: list[MixedSource] = []
    for k, raw in enumerate(raw_entries):
        where = f"source.mix[{k}]"
        if not isinstance(raw, Mapping):
            raise UserError(f"config: {where} must be a mapping {{backend, weight, ...}}, got {raw!r}")
        if "backend" not in raw:
            raise UserError(f"config: {where}.backend is missing (every mix entry names its backend)")
        if raw["backend"] not in MIXABLE and raw["backend"] in SOURCES.names():
            raise UserError(f"config: {where}.backend {raw['backend']!r} has a fixed list of images and cannot be mixed "
                            f"by weight (mixable: {', '.join(MIXABLE)}); use source.backend={raw['backend']}")
        head = build_section(MixEntry, {**config_section(cfg, "source")["mix_entry"], **raw}, where)
        if head.backend in (e.backend for e in entries):
            raise UserError(f"config: {where}.backend {head.backend!r} is already in source.mix (one entry per backend)")
        entry_cfg = _entry_config(cfg, raw, where)
        _check_entry_config(entry_cfg, where)
        entries.append(MixedSource(head.backend, head.weight, entry_cfg))
    return SourceMix(tuple(entries))
