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
    return settings


# ----------------------------------------------------------------------------------------- backends

@dataclass(frozen=True)
class BackendChoice:
    name: str
    reason: str  # one line, logged by rank 0 and recorded in the manifest


def source_context(source_name: str) -> dict[str, Any]:
    """What later stages may know about the source: does it render true start images (``oracle``)?"""
    cls = SOURCES.backend_class(source_name)
    return {"oracle": bool(getattr(cls, "oracle", False)), "source": source_name}


def resolve_backends(cfg: Config) -> dict[str, BackendChoice]:
    """``*.backend`` (auto or a name) -> the backend each stage uses, with the one-line reason."""
    name, reason = SOURCES.resolve(cfg.source.backend, cfg, {})
    choices = {"source": BackendChoice(name, reason)}
    context = source_context(name)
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
    """The backend objects of one process, each created (its models loaded) on first use: the main
    process of a ``workers`` > 1 build only plans, so it never loads removal/prompt/outpaint models."""

    def __init__(self, cfg: Config, names: Mapping[str, str]) -> None:
        self.cfg = cfg
        self.names = dict(names)

    @functools.cached_property
    def sources(self) -> SourceLoader:
        return SourceLoader(SOURCES.create(self.names["source"], self.cfg))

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
