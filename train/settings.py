"""The typed ``train``, ``data`` and ``loss`` sections of a training config (``data.augment`` is
:class:`train.augmentation.Augmentation`). Built by :func:`slotnet.sections.build_section`: the
range checks are the field rules, the values come from ``train/defaults.yaml`` and the user's YAML."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from slotnet.errors import UserError
from slotnet.framing import MODES as FRAMING_MODES
from slotnet.prompt_fusion import PROMPT_PROJECTIONS
from slotnet.sections import build_section, setting
from train.augmentation import Augmentation
from train.decoding import MISS_MODES

MAX_CACHE_MB = 2**20


@dataclass(frozen=True)
class TrainSettings:
    """``train.*``: the optimisation, checkpointing and logging schedule."""

    max_steps: int = setting(lo=1)
    batch_size: int = setting(lo=1)
    gradient_accumulation_steps: int = setting(lo=1)
    lr: float = setting(lo=0.0, lo_open=True)
    weight_decay: float = setting(lo=0.0)
    betas: tuple[float, float] = setting(lo=0.0, hi=1.0, hi_open=True)
    max_grad_norm: float | None = setting(lo=0.0, nullable=True)
    lr_scheduler: str = setting(choices=("cosine", "constant"))
    lr_warmup_steps: int = setting(lo=0)
    min_lr_ratio: float = setting(lo=0.0, hi=1.0)
    mixed_precision: str = setting(choices=("auto", "no", "bf16", "fp16"))
    cpu: bool = setting()
    threads: int | None = setting(lo=1, nullable=True)
    checkpointing_steps: int = setting(lo=1)
    checkpoints_total_limit: int | None = setting(lo=1, nullable=True)
    resume: str | None = setting(nullable=True)
    validation_steps: int = setting(lo=1)
    log_steps: int = setting(lo=1)
    image_steps: int = setting(lo=0)
    log_with: Any = setting(nullable=True)  # tracker names, checked by train.setup.resolve_trackers
    progress: bool = setting()
    record_keys: bool = setting()


@dataclass(frozen=True)
class DataSettings:
    """``data.*`` without ``augment``: where the shards are and how the loader streams them."""

    train: Any = setting(nullable=True)  # a datagen folder, a glob or a list of shards
    val: Any = setting(nullable=True)
    train_split: str = setting()
    val_split: str = setting()
    num_workers: int = setting(lo=0)
    prefetch_factor: int = setting(lo=1)
    shuffle_buffer: int = setting(lo=0)
    shuffle_initial: int = setting(lo=0)
    cache_mb: float = setting(lo=0.0, hi=MAX_CACHE_MB)
    reseed_steps: int | None = setting(lo=1, nullable=True)
    val_max_samples: int | None = setting(lo=1, nullable=True)
    framing: str = setting(choices=FRAMING_MODES)  # the crop the model trains (and validates) on
    framing_miss: str = setting(choices=MISS_MODES)  # a training crop that misses the slot: kept, or re-centred on it
    framing_departure: float = setting(lo=0.0, hi=1.0)  # share of two-region pairs trained on the departure's crop


@dataclass(frozen=True)
class LossSettings:
    """``loss.*``: the Dice + BCE mix and the grid it is computed on."""

    dice_weight: float = setting(lo=0.0)
    bce_weight: float = setting(lo=0.0)
    dice_eps: float = setting(lo=0.0)
    resolution: str = setting(choices=("low", "input"))
    change_negative_weight: float = setting(lo=0.0)  # extra BCE weight on changed pixels that are no slot
    change_negative_ramp_steps: int = setting(lo=0)  # the weight ramps up from 0 over these first steps (0 = none)

    def negative_weight_at(self, step: int) -> float:
        """The changed-negative BCE weight at optimizer step ``step`` (1-based): linear from 0 over the ramp."""
        if self.change_negative_ramp_steps <= 0:
            return self.change_negative_weight
        return self.change_negative_weight * min(1.0, step / self.change_negative_ramp_steps)


def train_settings(cfg: Mapping[str, Any]) -> TrainSettings:
    return build_section(TrainSettings, cfg["train"], "train")


def data_settings(cfg: Mapping[str, Any]) -> DataSettings:
    return build_section(DataSettings, cfg["data"], "data")


def loss_settings(cfg: Mapping[str, Any]) -> LossSettings:
    return build_section(LossSettings, cfg["loss"], "loss")


@dataclass(frozen=True)
class RunSettings:
    """The typed sections of one training config."""

    train: TrainSettings
    data: DataSettings
    augment: Augmentation
    loss: LossSettings


def check_config(cfg: Mapping[str, Any]) -> RunSettings:
    """Every section built and range-checked (one-line :class:`UserError` naming the key), data.train set."""
    settings = RunSettings(train_settings(cfg), data_settings(cfg), Augmentation.from_config(cfg["data"]["augment"]),
                           loss_settings(cfg))
    projection = cfg["model"]["prompt_projection"]
    if projection not in PROMPT_PROJECTIONS:  # checked before any data is read or a model is built
        raise UserError(f"model.prompt_projection {projection!r} is unknown (use one of {', '.join(PROMPT_PROJECTIONS)})")
    if settings.data.framing_departure > 0 and settings.data.framing != "arrival":
        raise UserError(f"data.framing_departure {settings.data.framing_departure:g} needs data.framing arrival "
                        f"(not {settings.data.framing}): the departure is the arrival crop's other candidate")
    if settings.data.train in (None, "", []):
        raise UserError("data.train is not set (a datagen output folder, a glob or a list of shards)")
    return settings
