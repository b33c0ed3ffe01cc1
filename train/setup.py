"""Setting up a training run: config checks, accelerator, model, optimizer, resume, data.

:func:`setup_run` turns a resolved config into a :class:`TrainingRun` that holds everything the loop
(:mod:`train.loop`) needs; it has no side effects beyond creating ``output_dir`` (with its parents),
the log file and, on the main process, ``config.yaml``.
"""
from __future__ import annotations

import json
import logging
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

import torch

from slotnet.config import Config, save_config
from slotnet.errors import UserError
from slotnet.folder_lock import FolderLock
from slotnet.model_card import CardFacts, datagen_datasets
from slotnet.progress import progress_bar
from slotnet.triplets import resolve_shards
from train.checkpointing import TrainingCard, TrainState, list_checkpoints, register_model_hooks, resolve_resume
from train.perf import configure_training
from train.settings import RunSettings, TrainSettings, check_config
from train.stream import DataState, make_train_loader
from train.validation import ValidationData, describe, resolve_validation_data

log = logging.getLogger("train")


@dataclass
class TrainingRun:
    """A set-up run. ``model`` is what ``accelerator.prepare`` returned (DDP-wrapped with several
    processes); ``unwrapped`` is the :class:`~slotnet.model.SlotNet` itself (same parameters)."""

    cfg: Config
    settings: RunSettings  # the typed sections of cfg
    output_dir: Path
    accelerator: Any
    model: torch.nn.Module
    unwrapped: Any  # SlotNet
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LambdaLR
    trainable: list[torch.nn.Parameter]
    state: TrainState
    data_state: DataState
    batches: Iterator[dict[str, Any]]  # the training stream, exactly the micro-batches still to run
    val_data: ValidationData | None
    no_val_reason: str  # why there is no validation ("" when there is)
    mixed_precision: str
    log_with: str | None
    resumed_from: str | None = None
    lock: Any = None  # the FolderLock on output_dir, released by run_training at the end
    progress: Any = None  # the step bar (slotnet.progress; silent off the main process or with train.progress=false)

    def advance(self, losses: Mapping[str, float]) -> None:
        """One optimizer step done: move the progress bar (rate, ETA) and show the loss."""
        if self.progress is not None:
            self.progress.set_postfix(loss=f"{losses.get('loss', float('nan')):.4f}", refresh=False)
            self.progress.update(1)

    def release(self) -> None:
        """Close the progress bar and give back the lock on ``output_dir`` (a second run may write there from now on)."""
        if self.progress is not None:
            self.progress.close()
        if self.lock is not None:
            self.lock.release()

    @property
    def max_steps(self) -> int:
        return self.settings.train.max_steps

    @property
    def accumulation(self) -> int:
        return self.settings.train.gradient_accumulation_steps


def lr_lambda(step: int, warmup_steps: int, max_steps: int, schedule: str, min_ratio: float) -> float:
    """LR multiplier after ``step`` optimizer steps: linear warmup to 1, then cosine to ``min_ratio`` or constant."""
    if warmup_steps > 0 and step < warmup_steps:
        return (step + 1) / warmup_steps
    if schedule == "constant":
        return 1.0
    span = max(1, max_steps - warmup_steps)
    progress = min(1.0, (step - warmup_steps) / span)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def resolve_data(spec: Any, split: str, key: str) -> list[str]:
    """Shard paths of ``data.train`` (a datagen folder uses ``split``); UserError names the key."""
    try:
        return resolve_shards(spec, split)
    except UserError as err:
        raise UserError(f"{key}: {err}") from None


def flat_hparams(cfg: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten the config for tensorboard hparams (only str/int/float/bool values; the rest as JSON)."""
    out: dict[str, Any] = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flat_hparams(value, name + "/"))
        elif isinstance(value, (bool, int, float, str)):
            out[name] = value
        else:
            out[name] = json.dumps(value)
    return out


def build_model(cfg: Config) -> Any:  # SlotNet
    """The model of ``cfg.model``: random preset, SAM weights, or a Slot-Net checkpoint folder."""
    from slotnet.checkpoints import slotnet_from_sam
    from slotnet.model import SlotNet, SlotNetConfig

    model_cfg = cfg.model
    init_from = model_cfg.init_from
    if init_from in (None, ""):
        model = SlotNet(SlotNetConfig.from_preset(
            model_cfg.preset, prompt=model_cfg.prompt, prompt_projection=model_cfg.prompt_projection,
            image_size=model_cfg.image_size, patch_size=model_cfg.patch_size,
            global_attention=model_cfg.global_attention, rel_pos=model_cfg.rel_pos,
        ))
    else:
        for key in ("global_attention", "rel_pos"):
            if model_cfg[key] is not None:
                raise UserError(f"model.{key} applies to a random init only; model.init_from {init_from} has its own attention")
        from slotnet.hub import resolve

        source = Path(resolve(init_from, "model.init_from"))  # a local path or a hub id org/name[@revision]
        config_json = source / "config.json"
        is_slotnet = source.is_dir() and config_json.is_file() and '"slotnet"' in config_json.read_text()
        if is_slotnet:
            model = SlotNet.from_pretrained(source)
            if model.prompt != model_cfg.prompt:
                raise UserError(f"model.prompt is {model_cfg.prompt!r} but the checkpoint {source} uses {model.prompt!r}")
            if model.config.prompt_projection != model_cfg.prompt_projection:
                raise UserError(f"model.prompt_projection is {model_cfg.prompt_projection!r} but the checkpoint {source} "
                                f"uses {model.config.prompt_projection!r}")
        else:
            model = slotnet_from_sam(source, prompt=model_cfg.prompt, prompt_projection=model_cfg.prompt_projection)
        if model_cfg.image_size is not None and int(model_cfg.image_size) != model.image_size:
            raise UserError(
                f"model.image_size is {model_cfg.image_size} but model.init_from {source} is a {model.image_size} px model"
            )
    model.config.framing = str(cfg.data.framing)  # saved with every checkpoint: inference frames pairs as training did
    model.set_trainable(list(model_cfg.train_parts))
    if model_cfg.gradient_checkpointing:
        model.gradient_checkpointing_enable()
    return model


def setup_logging(output_dir: Path, is_main: bool) -> None:
    """The ``train`` logger: stdout + ``<output_dir>/train.log`` on the main process, warnings only elsewhere."""
    log.setLevel(logging.INFO)
    log.propagate = False
    for handler in list(log.handlers):
        log.removeHandler(handler)
        handler.close()
    if not is_main:
        log.addHandler(logging.NullHandler())
        log.setLevel(logging.WARNING)
        return
    fmt = logging.Formatter("%(asctime)s %(levelname)s %(message)s", "%H:%M:%S")
    stream = logging.StreamHandler(sys.stdout)
    stream.setFormatter(fmt)
    log.addHandler(stream)
    file_handler = logging.FileHandler(output_dir / "train.log")
    file_handler.setFormatter(fmt)
    log.addHandler(file_handler)


def resolve_mixed_precision(name: str, use_cpu: bool) -> str:
    """``train.mixed_precision`` -> accelerate's ``no`` / ``bf16`` / ``fp16`` (:mod:`slotnet.devices` rules).

    ``auto`` is bf16 on a GPU with bf16 (fp16 on an older one) and fp32 (``no``) on CPU, even on a
    CPU with native bf16: the CPU recipe is fp32, bf16 there is opt-in (``train.mixed_precision=bf16``,
    emulated, with a warning, where the CPU has no native bf16). fp16 on CPU is refused.
    """
    from slotnet.devices import mixed_precision_name, resolve_dtype

    if name == "auto" and use_cpu:
        name = "no"
    return mixed_precision_name(resolve_dtype(name, "cpu" if use_cpu else "cuda", option="train.mixed_precision"))


def resolve_trackers(value: Any) -> str | None:
    """``train.log_with`` -> accelerate tracker names joined by commas (None for none).

    Any accelerate tracker (``tensorboard``, ``wandb``, ``mlflow``, ...), a comma list or a YAML list
    of them, or ``all`` (every installed one). A name accelerate does not know, or one whose
    package is not installed, is a :class:`UserError` naming the key.
    """
    from accelerate.tracking import get_available_trackers
    from accelerate.utils import LoggerType

    if value in (None, "", "none", []):
        return None
    names = [str(n).strip() for n in (value if isinstance(value, (list, tuple)) else str(value).split(",")) if str(n).strip()]
    known = sorted(t.value for t in LoggerType)
    installed = {str(getattr(t, "value", t)) for t in get_available_trackers()}
    for name in names:
        if name not in known:
            raise UserError(f"train.log_with: unknown tracker {name!r} (accelerate trackers: {', '.join(known)}, or none)")
        if name != "all" and name not in installed:
            raise UserError(f"train.log_with: the {name} tracker is not installed here (pip install {name}; installed: "
                            f"{', '.join(sorted(installed)) or 'none'})")
    return ",".join(names)


def make_accelerator(tcfg: TrainSettings, output_dir: Path) -> tuple[Any, str, str | None]:
    """(Accelerator, resolved mixed precision, tracker name or None)."""
    from accelerate import Accelerator
    from accelerate.utils import ProjectConfiguration

    use_cpu = tcfg.cpu or not torch.cuda.is_available()
    mixed_precision = resolve_mixed_precision(tcfg.mixed_precision, use_cpu)
    log_with = resolve_trackers(tcfg.log_with)
    accelerator = Accelerator(
        mixed_precision=mixed_precision,
        gradient_accumulation_steps=tcfg.gradient_accumulation_steps,
        log_with=None if log_with is None else log_with.split(","),
        project_config=ProjectConfiguration(project_dir=str(output_dir), logging_dir=str(output_dir / "logs")),
        cpu=use_cpu,
    )
    return accelerator, mixed_precision, log_with


def make_optimizer(cfg: Config, tcfg: TrainSettings, model: torch.nn.Module, optimizer_kwargs: Mapping[str, Any] | None = None,
                   ) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LambdaLR, list[torch.nn.Parameter]]:
    """AdamW over the trainable parameters and its warmup + cosine/constant schedule.

    ``optimizer_kwargs`` come from :func:`train.perf.configure_training` (the fused CPU kernel).
    """
    trainable = [p for p in model.parameters() if p.requires_grad]
    if not trainable:
        raise UserError(f"model.train_parts {list(cfg.model.train_parts)} leaves nothing to train")
    optimizer = torch.optim.AdamW(trainable, lr=tcfg.lr, betas=tcfg.betas, weight_decay=tcfg.weight_decay,
                                  **dict(optimizer_kwargs or {}))
    warmup, max_steps, schedule, floor = tcfg.lr_warmup_steps, tcfg.max_steps, tcfg.lr_scheduler, tcfg.min_lr_ratio
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: lr_lambda(s, warmup, max_steps, schedule, floor))
    return optimizer, scheduler, trainable


def restore(accelerator: Any, state: TrainState, resume_path: Path, accumulation: int) -> DataState:
    """``accelerator.load_state`` (model, optimizer, scheduler, RNG, TrainState) -> this rank's data position."""
    accelerator.load_state(str(resume_path))
    rank, world = accelerator.process_index, accelerator.num_processes
    if state.world_size == world and len(state.data) == world:
        data_state = DataState()
        data_state.load_state_dict(state.data[rank])
        how = f"data position restored (micro-batch {data_state.batches})"
    else:
        # Different process count: the old streams cannot be continued; start fresh ones at this step.
        data_state = DataState(batches=state.step * accumulation)
        how = f"data streams restarted (checkpoint has {state.world_size} processes, this run {world})"
    log.info("resumed from %s at step %d: model, optimizer, scheduler, RNG restored; %s", resume_path, state.step, how)
    state.world_size = world
    return data_state


def setup_run(cfg: Config) -> TrainingRun:
    """Everything before the first step (see module doc). Collective with several processes.

    The run holds the lock on ``output_dir`` from here on (:meth:`TrainingRun.release` gives it back;
    a setup that fails gives it back at once).
    """
    settings = check_config(cfg)
    output_dir = Path(str(cfg.output_dir))
    output_dir.mkdir(parents=True, exist_ok=True)  # like mkdir -p: missing parents too
    accelerator, mixed_precision, log_with = make_accelerator(settings.train, output_dir)
    # one run per output_dir: each process of a second run stops here with one line naming the first
    lock = FolderLock(output_dir / f".train-rank{accelerator.process_index}.lock", f"output_dir {output_dir}",
                      "training run").acquire()
    try:
        return _setup_locked(cfg, settings, output_dir, accelerator, mixed_precision, log_with, lock)
    except BaseException:
        lock.release()
        raise


def _setup_locked(cfg: Config, settings: RunSettings, output_dir: Path, accelerator: Any, mixed_precision: str, log_with: str | None,
                  lock: FolderLock) -> TrainingRun:
    from accelerate.utils import set_seed

    tcfg, data = settings.train, settings.data
    rank, world = accelerator.process_index, accelerator.num_processes
    setup_logging(output_dir, accelerator.is_main_process)
    perf = configure_training(cfg, use_cpu=accelerator.device.type == "cpu")  # threads, fused AdamW
    set_seed(int(cfg.seed) + rank)  # per-rank torch/numpy/random seeds; the data streams have their own

    train_shards = resolve_data(data.train, data.train_split, "data.train")
    val_data, no_val_reason = resolve_validation_data(data.val, data.val_split, data.val_max_samples, data.framing)
    if val_data is None:
        log.warning("%s: validation is skipped and best/ = final/", no_val_reason)

    model = build_model(cfg)
    optimizer, scheduler, trainable = make_optimizer(cfg, tcfg, model, perf.optimizer_kwargs)
    prepared, optimizer = accelerator.prepare(model, optimizer)
    state = TrainState(world_size=world)
    model.card = TrainingCard(CardFacts(base_model=None if cfg.model.init_from in (None, "") else str(cfg.model.init_from),
                                        data_config=cfg.data.to_dict(), datasets=datagen_datasets(cfg.data.train)), state)
    accelerator.register_for_checkpointing(scheduler)
    accelerator.register_for_checkpointing(state)
    register_model_hooks(accelerator)

    accumulation = tcfg.gradient_accumulation_steps
    resume_path = resolve_resume(tcfg.resume, output_dir)
    if tcfg.resume == "latest" and resume_path is None:
        log.info("train.resume=latest: no checkpoint in %s, starting from step 0", output_dir)
    elif resume_path is None and list_checkpoints(output_dir):
        log.warning("%s already holds checkpoints; starting from step 0 (train.resume=latest continues them)", output_dir)
    data_state = DataState() if resume_path is None else restore(accelerator, state, resume_path, accumulation)
    if accelerator.is_main_process:
        save_config(cfg, output_dir / "config.yaml")
    if log_with is not None:
        accelerator.init_trackers("slotnet", config=flat_hparams(cfg) if state.step == 0 else None)

    max_steps = tcfg.max_steps
    reseed_steps = data.reseed_steps or tcfg.checkpointing_steps
    unwrapped = accelerator.unwrap_model(prepared)
    loader = make_train_loader(
        train_shards, cfg, image_size=unwrapped.image_size, rank=rank, world_size=world,
        start_batch=data_state.batches, end_batch=max_steps * accumulation,
        segment_batches=reseed_steps * accumulation, positions=data_state.positions,
    )
    log.info(
        "training %s px Slot-Net (%s, %d trainable params) on %d train shards; validation on %s; %d process(es), "
        "batch %d x %d accumulation, steps %d -> %d, mixed precision %s",
        unwrapped.image_size, cfg.model.preset if cfg.model.init_from is None else cfg.model.init_from,
        sum(p.numel() for p in trainable), len(train_shards), describe(val_data) if val_data else "nothing", world,
        tcfg.batch_size, accumulation, state.step, max_steps, mixed_precision,
    )
    return TrainingRun(
        cfg=cfg, settings=settings, output_dir=output_dir, accelerator=accelerator, model=prepared, unwrapped=unwrapped,
        optimizer=optimizer, scheduler=scheduler, trainable=trainable, state=state, data_state=data_state,
        batches=iter(loader), val_data=val_data, no_val_reason=no_val_reason, mixed_precision=mixed_precision,
        log_with=log_with, resumed_from=str(resume_path) if resume_path is not None else None, lock=lock,
        progress=progress_bar(max_steps, "train", "step", enabled=accelerator.is_main_process and bool(tcfg.progress),
                              initial=min(state.step, max_steps)),
    )
