"""The stages of a build: which backend each stage uses (and why), the config checks, and the
backend objects of one process, created on first use."""
from __future__ import annotations

import functools
import sys
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from datagen.canvas import CanvasSettings
from datagen.outpaint import OUTPAINT
from datagen.outpaint.procedural import OutpaintRandomization
from datagen.pipeline.source_mix import SourceMix, parse_mix
from datagen.prompts import PROMPTS
from datagen.removal import REMOVAL
from datagen.render.randomize import RenderRandomization
from datagen.sources import SOURCES
from datagen.stage_types import PROMPT_KEYS, ObjectCentricImage, Outpainter, PromptGenerator, PromptResult, Removal, Source
from slotnet.config import Config
from slotnet.errors import SampleError, UserError
from slotnet.registry import BackendRegistry
from slotnet.sections import build_section, setting
from slotnet.seeding import derive_seed

STAGES = ("source", "removal", "prompts", "outpaint")
REGISTRIES: dict[str, BackendRegistry] = {"source": SOURCES, "removal": REMOVAL, "prompts": PROMPTS, "outpaint": OUTPAINT}

Log = Callable[[str], None]
MIX_JOIN = "+"  # the source "name" of a mix: its backends joined, as the log, the manifest and the context see it


def stderr_log(message: str) -> None:
    print(f"datagen: {message}", file=sys.stderr, flush=True)


@dataclass(frozen=True)
class BuildSettings:
    """The build-wide keys of a datagen config (the top level and its small sections), range-checked;
    each stage's own section (canvas.*, source.*, outpaint.*) is checked by that stage's settings class."""

    num_sources: int = setting(lo=1)
    per_slot: int = setting(lo=1)
    slots_per_source: int | None = setting(lo=1, nullable=True)
    workers: int = setting(lo=1)
    rank_timeout_s: float = setting(lo=0.0, lo_open=True, key="ranks.timeout_s")
    val_fraction: float = setting(lo=0.0, hi=1.0, hi_open=True, key="splits.val")
    test_fraction: float = setting(lo=0.0, hi=1.0, hi_open=True, key="splits.test")
    shard_max_samples: int = setting(lo=1, key="shards.max_samples")
    jpeg_quality: int = setting(lo=1, hi=100, key="shards.jpeg_quality")
    prompt_granularity: str = setting(choices=("task", "source"), key="prompts.granularity")
    prompt_variants: int = setting(lo=1, key="prompts.variants")


def validate_config(cfg: Config) -> BuildSettings:
    """Range checks the type checks of load_config cannot do (one-line UserErrors naming the key)."""
    settings = build_section(BuildSettings, cfg, "")
    if settings.val_fraction + settings.test_fraction >= 1:
        raise UserError(f"config: splits.test must be such that splits.val + splits.test < 1, got {cfg.splits.test!r}")
    # each stage checks its own keys, here before anything runs: canvas.*, the renderer's source.*,
    # the procedural backgrounds' outpaint.*
    CanvasSettings.from_config(cfg)
    RenderRandomization.from_config(cfg)
    OutpaintRandomization.from_config(cfg)
    parse_mix(cfg)  # each entry's own source.* and canvas.* overrides
    return settings


# ----------------------------------------------------------------------------------------- backends

@dataclass(frozen=True)
class BackendChoice:
    name: str
    reason: str  # one line, logged by rank 0 and recorded in the manifest


def source_context(source_name: str) -> dict[str, Any]:
    """What later stages may know about the source: does it render true start images (``oracle``)?
    A mix (``procedural+scene3d``) is oracle when every one of its sources is."""
    classes = [SOURCES.backend_class(name) for name in source_name.split(MIX_JOIN)]
    return {"oracle": all(bool(getattr(cls, "oracle", False)) for cls in classes), "source": source_name}


def resolve_source(cfg: Config) -> BackendChoice:
    """``source.backend`` (auto or a name), or the backends of ``source.mix`` joined by ``+``."""
    mix = parse_mix(cfg)
    if mix is None:
        return BackendChoice(*SOURCES.resolve(cfg.source.backend, cfg, {}))
    for entry in mix.entries:  # a named backend that cannot run here stops the build with its reason
        SOURCES.resolve(entry.backend, entry.cfg, {})
    total = sum(e.weight for e in mix.entries)
    shares = ", ".join(f"{e.backend} {100 * e.weight / total:.0f} %" for e in mix.entries)
    return BackendChoice(MIX_JOIN.join(mix.names), f"source: mix -> {shares} of each task's {cfg.num_sources} sources (source.mix)")


def resolve_backends(cfg: Config) -> dict[str, BackendChoice]:
    """``*.backend`` (auto or a name) -> the backend each stage uses, with the one-line reason."""
    choices = {"source": resolve_source(cfg)}
    context = source_context(choices["source"].name)
    for stage in ("removal", "prompts", "outpaint"):
        chosen, why = REGISTRIES[stage].resolve(cfg[stage].backend, cfg, context)
        choices[stage] = BackendChoice(chosen, why)
    return choices


class SourceLoader:
    """``source.load`` (deterministic) with a one-image cache: the shard-packing probe render is
    kept and served again when that source is built, so each source is rendered once."""

    def __init__(self, source: Source) -> None:
        self.source = source
        self._kept: tuple[tuple[str, str, int], ObjectCentricImage] | None = None

    def source_ids(self, task: str) -> list[str]:
        return self.source.source_ids(task)

    def load(self, task: str, source_id: str, seed: int, keep: bool = False) -> ObjectCentricImage:
        """The source's image; ``keep``: hold it (replacing the held one) for the next load of it."""
        key = (task, source_id, seed)
        if self._kept is not None and self._kept[0] == key:
            image = self._kept[1]
            if not keep:
                self._kept = None
            return image
        image = self.source.load(task, source_id, seed)
        if keep:
            self._kept = (key, image)
        return image


class PromptBook:
    """Scene prompts, one generation per (task, backend, model, granularity unit, variant)."""

    def __init__(self, generator: PromptGenerator, backend_name: str, prompts_cfg: Config, base_seed: int) -> None:
        self.generator = generator
        self.backend_name = backend_name
        self.granularity = str(prompts_cfg.granularity)
        self.model = prompts_cfg.model
        self.variants = int(prompts_cfg.variants)
        self.base_seed = int(base_seed)
        self._cache: dict[tuple, PromptResult] = {}

    def get(self, task: str, source_id: str, variant: int) -> PromptResult:
        unit = task if self.granularity == "task" else source_id
        key = (task, self.backend_name, self.model, self.granularity, unit, variant)
        if key not in self._cache:
            seed = derive_seed(self.base_seed, "prompt", task, self.granularity, unit, variant)
            result = self.generator.generate(task, seed)
            if tuple(sorted(result.prompt)) != tuple(sorted(PROMPT_KEYS)):
                raise SampleError(f"prompts backend {self.backend_name}: prompt keys {sorted(result.prompt)} != {list(PROMPT_KEYS)}")
            self._cache[key] = result
        return self._cache[key]

    def variant_of(self, aug: int) -> int:
        """Augmentation ``aug`` uses prompt variant ``aug % prompts.variants``."""
        return aug % self.variants


class StageBackends:
    """The backend objects of one process, each created (its models loaded) on first use: a process
    that only plans (a rank with nothing pending) never loads removal/prompt/outpaint models."""

    def __init__(self, cfg: Config, names: Mapping[str, str]) -> None:
        self.cfg = cfg
        self.names = dict(names)
        self._loaders: dict[str, SourceLoader] = {}

    @functools.cached_property
    def mix(self) -> SourceMix | None:
        return parse_mix(self.cfg)

    @property
    def source_names(self) -> list[str]:
        """The source backends of the build: the one of ``source.backend``, or those of ``source.mix``."""
        return self.names["source"].split(MIX_JOIN)

    def source_config(self, name: str) -> Config:
        """The config the items of source ``name`` are made with (a mix entry's overrides applied)."""
        return self.cfg if self.mix is None else self.mix.entry(name).cfg

    def loader(self, name: str) -> SourceLoader:
        if name not in self._loaders:
            self._loaders[name] = SourceLoader(SOURCES.create(name, self.source_config(name)))
        return self._loaders[name]

    @property
    def sources(self) -> SourceLoader:
        """The loader of a single-source build."""
        (name,) = self.source_names
        return self.loader(name)

    @functools.cached_property
    def removal(self) -> Removal:
        return REMOVAL.create(self.names["removal"], self.cfg)

    @functools.cached_property
    def prompts(self) -> PromptBook:
        generator = PROMPTS.create(self.names["prompts"], self.cfg)
        return PromptBook(generator, self.names["prompts"], self.cfg.prompts, self.cfg.seed)

    @functools.cached_property
    def outpaint(self) -> Outpainter:
        return OUTPAINT.create(self.names["outpaint"], self.cfg)
