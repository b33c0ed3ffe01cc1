"""The Slot-Net training loop on accelerate: iteration based, exactly resumable.

One optimizer step = ``train.gradient_accumulation_steps`` micro-batches of ``train.batch_size``
samples on every process. What happens, in order:

* the model is built (random tiny preset, SAM weights or a Slot-Net folder), everything but
  ``model.train_parts`` is frozen (``SlotNet.set_trainable``: prompt encoder, IoU head, unused
  mask-token MLPs never train), so DDP needs no ``find_unused_parameters``;
* AdamW over the trainable parameters, linear warmup then cosine (or constant) LR, clipping;
* ``checkpoint-{step}`` via ``accelerator.save_state`` every ``train.checkpointing_steps`` and at the
  last step, pruned to ``train.checkpoints_total_limit``; it holds model, optimizer, scheduler,
  RNG states and the data position of every rank (``train_state.json`` is a readable copy);
* validation every ``train.validation_steps`` (and at the end): mean IoU / F1 over images with
  :mod:`slotnet.metrics`; the best by IoU goes to ``best/``, the last model to ``final/``
  (``SlotNet.save_pretrained`` of the unwrapped model);
* SIGINT/SIGTERM: the current step finishes, a checkpoint is written, the run exits (ranks agree on
  the step through an all-reduce, so they stay in step);
* a non-finite loss stops with :class:`NonFiniteLossError` naming the step and the sample keys.
"""
from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import re
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import numpy as np
import torch

from slotnet.config import Config, save_config
from slotnet.errors import UserError
from slotnet.triplets import MANIFEST_NAME, resolve_shards
from train.data import DataState, StreamPosition, make_train_loader, make_val_loader
from train.losses import mask_loss

log = logging.getLogger("train")

CHECKPOINT_RE = re.compile(r"^checkpoint-(\d+)$")
STATE_FILE = "train_state.json"


class NonFiniteLossError(UserError):
    """The loss became NaN or infinite (usually a too-high ``train.lr`` or fp16 overflow)."""


@dataclass
class TrainState:
    """Everything of the loop's own that a checkpoint must hold (registered for checkpointing)."""

    step: int = 0
    best_iou: float = -1.0
    best_step: int = -1
    samples_seen: int = 0
    world_size: int = 1
    data: list[dict[str, Any]] = field(default_factory=list)  # one DataState dict per rank

    def state_dict(self) -> dict[str, Any]:
        return {"step": self.step, "best_iou": self.best_iou, "best_step": self.best_step,
                "samples_seen": self.samples_seen, "world_size": self.world_size, "data": self.data}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.step = int(state["step"])
        self.best_iou = float(state["best_iou"])
        self.best_step = int(state["best_step"])
        self.samples_seen = int(state["samples_seen"])
        self.world_size = int(state["world_size"])
        self.data = list(state["data"])


@dataclass
class TrainResult:
    step: int
    output_dir: Path
    interrupted: str | None = None  # "SIGINT" | "SIGTERM" when stopped by a signal
    resumed_from: str | None = None
    val: dict[str, Any] | None = None
    bad_samples: int = 0


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------


def lr_lambda(step: int, warmup_steps: int, max_steps: int, schedule: str, min_ratio: float) -> float:
    """LR multiplier after ``step`` optimizer steps: linear warmup to 1, then cosine to ``min_ratio`` or constant."""
    if warmup_steps > 0 and step < warmup_steps:
        return (step + 1) / warmup_steps
    if schedule == "constant":
        return 1.0
    span = max(1, max_steps - warmup_steps)
    progress = min(1.0, (step - warmup_steps) / span)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def list_checkpoints(output_dir: Path) -> list[tuple[int, Path]]:
    """``checkpoint-{step}`` folders of a run, sorted by step."""
    if not output_dir.is_dir():
        return []
    found = []
    for child in output_dir.iterdir():
        match = CHECKPOINT_RE.match(child.name)
        if match and child.is_dir():
            found.append((int(match.group(1)), child))
    return sorted(found)


def resolve_resume(resume: str | None, output_dir: Path) -> Path | None:
    """``train.resume``: null -> None; ``latest`` -> newest checkpoint (None if there is none); else a path."""
    if resume in (None, "", False):
        return None
    if str(resume) == "latest":
        found = list_checkpoints(output_dir)
        return found[-1][1] if found else None
    path = Path(str(resume))
    if not path.is_dir() or not (path / STATE_FILE).is_file():
        raise UserError(f"train.resume: {path} is not a checkpoint folder (no {STATE_FILE})")
    return path


def resolve_data(spec: Any, split: str, key: str) -> list[str]:
    """Shard paths of ``data.train``/``data.val`` (a datagen folder uses ``split``); UserError names the key."""
    try:
        return resolve_shards(spec, split)
    except UserError as err:
        raise UserError(f"{key}: {err}") from None


def _manifest_count(spec: Any, split: str) -> int | None:
    """Samples of ``split`` in a datagen folder's manifest (None when unknown)."""
    path = Path(str(spec)) / MANIFEST_NAME
    if isinstance(spec, (list, tuple)) or not path.is_file():
        return None
    manifest = json.loads(path.read_text())
    return sum(int(s.get("count", 0)) for s in manifest["shards"] if s.get("split") == split)


def _flat_hparams(cfg: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten the config for tensorboard hparams (only str/int/float/bool values)."""
    out: dict[str, Any] = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flat_hparams(value, name + "/"))
        elif isinstance(value, (bool, int, float, str)):
            out[name] = value
        else:
            out[name] = json.dumps(value)
    return out


def build_model(cfg: Config):  # -> SlotNet
    """The model of ``cfg.model``: random preset, SAM weights, or a Slot-Net checkpoint folder."""
    from slotnet.checkpoints import slotnet_from_sam
    from slotnet.model import SlotNet, SlotNetConfig

    model_cfg = cfg.model
    init_from = model_cfg.init_from
    if init_from in (None, ""):
        model = SlotNet(SlotNetConfig.from_preset(
            model_cfg.preset, prompt=model_cfg.prompt, image_size=model_cfg.image_size, patch_size=model_cfg.patch_size
        ))
    else:
        source = Path(str(init_from))
        if not source.exists():
            raise UserError(f"model.init_from: {source} does not exist")
        config_json = source / "config.json"
        is_slotnet = source.is_dir() and config_json.is_file() and '"slotnet"' in config_json.read_text()
        if is_slotnet:
            model = SlotNet.from_pretrained(source)
            if model.prompt != model_cfg.prompt:
                raise UserError(f"model.prompt is {model_cfg.prompt!r} but the checkpoint {source} uses {model.prompt!r}")
        else:
            model = slotnet_from_sam(source, prompt=model_cfg.prompt)
        if model_cfg.image_size is not None and int(model_cfg.image_size) != model.image_size:
            raise UserError(
                f"model.image_size is {model_cfg.image_size} but model.init_from {source} is a {model.image_size} px model"
            )
    model.set_trainable(list(model_cfg.train_parts))
    if model_cfg.gradient_checkpointing:
        model.gradient_checkpointing_enable()
    return model


def prediction_panel(start: torch.Tensor, prompt: torch.Tensor, pred: torch.Tensor, gt: torch.Tensor) -> np.ndarray:
    """One row ``start | prompt | prediction | ground truth`` as uint8 (S, 4S, 3).

    ``start``/``prompt`` uint8 (3, S, S); ``pred``/``gt`` bool (S, S) (drawn white on black).
    """
    def rgb(mask: torch.Tensor) -> np.ndarray:
        return np.repeat((mask.cpu().numpy().astype(np.uint8) * 255)[..., None], 3, axis=2)

    tiles = [start.permute(1, 2, 0).cpu().numpy(), prompt.permute(1, 2, 0).cpu().numpy(), rgb(pred), rgb(gt)]
    return np.concatenate(tiles, axis=1)


class StopFlag:
    """Set by SIGINT/SIGTERM; the loop checks it after every step (handlers restored on exit)."""

    def __init__(self) -> None:
        self.signal_name: str | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> "StopFlag":
        if threading_is_main():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.signal_name = signal.Signals(signum).name
        log.warning("%s received: finishing this step, then saving a checkpoint", self.signal_name)

    def __exit__(self, *exc: Any) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


def threading_is_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def setup_logging(output_dir: Path, is_main: bool) -> None:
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
    output_dir.mkdir(parents=True, exist_ok=True)
    file_handler = logging.FileHandler(output_dir / "train.log")
    file_handler.setFormatter(fmt)
    log.addHandler(file_handler)


# --------------------------------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------------------------------


def run_training(cfg: Config, step_hook: Callable[[int], None] | None = None) -> TrainResult:
    """Train Slot-Net as ``cfg`` says (see module doc). ``step_hook(step)`` runs after each step (tests)."""
    from accelerate import Accelerator
    from accelerate.utils import ProjectConfiguration, set_seed

    output_dir = Path(str(cfg.output_dir))
    tcfg = cfg.train
    if tcfg.max_steps < 1:
        raise UserError(f"train.max_steps must be >= 1, got {tcfg.max_steps}")
    if tcfg.batch_size < 1 or tcfg.gradient_accumulation_steps < 1:
        raise UserError("train.batch_size and train.gradient_accumulation_steps must be >= 1")
    if tcfg.checkpointing_steps < 1 or tcfg.validation_steps < 1:
        raise UserError("train.checkpointing_steps and train.validation_steps must be >= 1")
    if tcfg.lr_scheduler not in ("cosine", "constant"):
        raise UserError(f"train.lr_scheduler must be cosine or constant, got {tcfg.lr_scheduler!r}")
    if cfg.loss.resolution not in ("low", "input"):
        raise UserError(f"loss.resolution must be low or input, got {cfg.loss.resolution!r}")
    if cfg.data.train in (None, "", []):
        raise UserError("data.train is not set (a datagen output folder, a glob or a list of shards)")
    if tcfg.threads:
        torch.set_num_threads(int(tcfg.threads))

    use_cpu = bool(tcfg.cpu) or not torch.cuda.is_available()
    mixed_precision = tcfg.mixed_precision
    if mixed_precision == "auto":
        mixed_precision = "no" if use_cpu else "bf16"
    if mixed_precision not in ("no", "bf16", "fp16"):
        raise UserError(f"train.mixed_precision must be auto, no, bf16 or fp16, got {mixed_precision!r}")
    log_with = None if tcfg.log_with in (None, "none") else tcfg.log_with
    accelerator = Accelerator(
        mixed_precision=mixed_precision,
        gradient_accumulation_steps=int(tcfg.gradient_accumulation_steps),
        log_with=log_with,
        project_config=ProjectConfiguration(project_dir=str(output_dir), logging_dir=str(output_dir / "logs")),
        cpu=use_cpu,
    )
    rank, world = accelerator.process_index, accelerator.num_processes
    setup_logging(output_dir, accelerator.is_main_process)
    set_seed(int(cfg.seed) + rank)  # per-rank torch/numpy/random seeds; the data streams have their own

    train_shards = resolve_data(cfg.data.train, cfg.data.train_split, "data.train")
    val_shards: list[str] = []
    if cfg.data.val not in (None, "", []):
        val_shards = resolve_data(cfg.data.val, cfg.data.val_split, "data.val")
        if not val_shards or _manifest_count(cfg.data.val, cfg.data.val_split) == 0:
            log.warning("data.val %s has an empty %s split: validation is skipped and best/ = final/",
                        cfg.data.val, cfg.data.val_split)
            val_shards = []
    else:
        log.warning("data.val is not set: validation is skipped and best/ = final/")

    model = build_model(cfg)
    image_size = model.image_size
    trainable = [p for p in model.parameters() if p.requires_grad]
    if not trainable:
        raise UserError(f"model.train_parts {list(cfg.model.train_parts)} leaves nothing to train")
    optimizer = torch.optim.AdamW(trainable, lr=float(tcfg.lr), betas=tuple(tcfg.betas), weight_decay=float(tcfg.weight_decay))
    max_steps = int(tcfg.max_steps)
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer,
        lambda s: lr_lambda(s, int(tcfg.lr_warmup_steps), max_steps, tcfg.lr_scheduler, float(tcfg.min_lr_ratio)),
    )
    model, optimizer = accelerator.prepare(model, optimizer)
    state = TrainState(world_size=world)
    accelerator.register_for_checkpointing(scheduler)
    accelerator.register_for_checkpointing(state)

    resume_path = resolve_resume(tcfg.resume, output_dir)
    data_state = DataState()
    resumed_from = None
    if tcfg.resume == "latest" and resume_path is None:
        log.info("train.resume=latest: no checkpoint in %s, starting from step 0", output_dir)
    elif resume_path is None and list_checkpoints(output_dir):
        log.warning("%s already holds checkpoints; starting from step 0 (train.resume=latest continues them)", output_dir)
    if resume_path is not None:
        accelerator.load_state(str(resume_path))
        resumed_from = str(resume_path)
        if state.world_size == world and len(state.data) == world:
            data_state.load_state_dict(state.data[rank])
            how = f"data position restored (micro-batch {data_state.batches})"
        else:
            # Different process count: the old streams cannot be continued; start fresh ones at this step.
            data_state = DataState(batches=state.step * int(tcfg.gradient_accumulation_steps))
            how = f"data streams restarted (checkpoint has {state.world_size} processes, this run {world})"
        log.info("resumed from %s at step %d: model, optimizer, scheduler, RNG restored; %s",
                 resume_path, state.step, how)
        state.world_size = world
    if accelerator.is_main_process:
        save_config(cfg, output_dir / "config.yaml")
    if log_with is not None:
        accelerator.init_trackers("slotnet", config=_flat_hparams(cfg) if state.step == 0 else None)

    accumulation = int(tcfg.gradient_accumulation_steps)
    reseed_steps = int(cfg.data.reseed_steps or tcfg.checkpointing_steps)
    loader = make_train_loader(
        train_shards, cfg, image_size=image_size, rank=rank, world_size=world,
        start_batch=data_state.batches, end_batch=max_steps * accumulation,
        segment_batches=reseed_steps * accumulation, positions=data_state.positions,
    )
    unwrapped = accelerator.unwrap_model(model)
    log.info(
        "training %s px Slot-Net (%s, %d trainable params) on %d train shards, %d val shards; %d process(es), "
        "batch %d x %d accumulation, steps %d -> %d, mixed precision %s",
        image_size, cfg.model.preset if cfg.model.init_from is None else cfg.model.init_from,
        sum(p.numel() for p in trainable), len(train_shards), len(val_shards), world,
        tcfg.batch_size, accumulation, state.step, max_steps, mixed_precision,
    )

    def save_checkpoint(step: int) -> Path:
        """Prune to the limit (oldest first), gather every rank's data position, save_state."""
        path = output_dir / f"checkpoint-{step}"
        gathered = _gather_objects(accelerator, data_state.state_dict())
        state.data = gathered
        limit = tcfg.checkpoints_total_limit
        if accelerator.is_main_process and limit is not None and limit > 0:
            existing = [p for s, p in list_checkpoints(output_dir) if s != step]
            for old in existing[: max(0, len(existing) - (int(limit) - 1))]:
                shutil.rmtree(old, ignore_errors=True)
        accelerator.wait_for_everyone()
        accelerator.save_state(str(path))
        if accelerator.is_main_process:
            (path / STATE_FILE).write_text(json.dumps(state.state_dict(), indent=1))
        accelerator.wait_for_everyone()
        log.info("saved %s", path)
        return path

    def export(folder: str) -> None:
        if accelerator.is_main_process:
            target = output_dir / folder
            if target.exists():
                shutil.rmtree(target)
            unwrapped.save_pretrained(target)
        accelerator.wait_for_everyone()

    def validate(step: int) -> dict[str, Any] | None:
        if not val_shards:
            return None
        scores = evaluate_loader(
            accelerator, unwrapped, make_val_loader(val_shards, cfg, image_size=image_size, rank=rank, world_size=world)
        )
        if scores["n"] == 0:
            log.warning("validation at step %d saw no samples", step)
            return None
        log.info("step %d validation: IoU %.2f F1 %.2f over %d images", step, scores["iou"], scores["f1"], scores["n"])
        accelerator.log({"val/iou": scores["iou"], "val/f1": scores["f1"]}, step=step)
        if scores["iou"] > state.best_iou:
            state.best_iou, state.best_step = float(scores["iou"]), step
            export("best")
            if accelerator.is_main_process:
                (output_dir / "best" / "val_scores.json").write_text(json.dumps({"step": step, **scores}, indent=1))
        return scores

    last_val: dict[str, Any] | None = None
    window_start, window_samples = time.perf_counter(), 0
    batch_iter = iter(loader)
    interrupted: str | None = None
    keys_file = None
    if tcfg.record_keys:
        (output_dir / "keys").mkdir(parents=True, exist_ok=True)
        keys_file = open(output_dir / "keys" / f"rank-{rank}.txt", "a", buffering=1)
    with StopFlag() as stop, _closing(keys_file):
        while state.step < max_steps:
            model.train()
            sums = {"loss": 0.0, "dice": 0.0, "bce": 0.0}
            for _micro in range(accumulation):
                batch = next(batch_iter)
                data_state.consume(batch)
                if keys_file is not None:
                    keys_file.write(f"{state.step + 1} {batch['index']} {' '.join(batch['keys'])}\n")
                for message in batch["errors"]:
                    log.warning("skipped bad sample: %s", message)
                start = batch["start"].to(accelerator.device, non_blocking=True)
                end = batch["end"].to(accelerator.device, non_blocking=True)
                mask = batch["mask"].to(accelerator.device, non_blocking=True)
                valid_hw = batch["valid_hw"].to(accelerator.device)
                with accelerator.accumulate(model):
                    pixel_start, pixel_prompt = unwrapped.prepare_letterboxed(start, end, valid_hw)
                    low_res = model(pixel_start, pixel_prompt)
                    losses = mask_loss(
                        low_res, mask, image_size=image_size, resolution=cfg.loss.resolution,
                        dice_weight=float(cfg.loss.dice_weight), bce_weight=float(cfg.loss.bce_weight),
                        dice_eps=float(cfg.loss.dice_eps),
                    )
                    _check_finite(accelerator, losses["loss"], state.step + 1, batch["keys"])
                    accelerator.backward(losses["loss"])
                    if accelerator.sync_gradients and tcfg.max_grad_norm:
                        accelerator.clip_grad_norm_(trainable, float(tcfg.max_grad_norm))
                    optimizer.step()
                    optimizer.zero_grad(set_to_none=True)
                for name in sums:
                    sums[name] += float(losses[name].detach()) / accumulation
            scheduler.step()
            state.step += 1
            step = state.step
            step_samples = int(tcfg.batch_size) * accumulation * world
            state.samples_seen += step_samples
            window_samples += step_samples

            if step % int(tcfg.log_steps) == 0 or step == max_steps:
                with torch.no_grad():
                    pred = unwrapped.upscale_logits(low_res.detach().float())[:, 0] > 0
                    from slotnet.metrics import batch_mask_scores

                    train_iou = float(batch_mask_scores(pred.cpu(), batch["mask"])["iou"].mean()) * 100
                reduced = accelerator.reduce(
                    torch.tensor([sums["loss"], sums["dice"], sums["bce"], train_iou], device=accelerator.device), "mean"
                )
                elapsed = time.perf_counter() - window_start
                scalars = {
                    "train/loss": float(reduced[0]), "train/dice": float(reduced[1]), "train/bce": float(reduced[2]),
                    "train/iou": float(reduced[3]), "train/lr": float(scheduler.get_last_lr()[0]),
                    "train/samples_per_s": window_samples / max(elapsed, 1e-9),
                    "data/bad_samples": float(data_state.bad_samples),
                }
                accelerator.log(scalars, step=step)
                log.info("step %d/%d loss %.4f (dice %.4f bce %.4f) IoU %.1f lr %.2e %.1f samples/s",
                         step, max_steps, scalars["train/loss"], scalars["train/dice"], scalars["train/bce"],
                         scalars["train/iou"], scalars["train/lr"], scalars["train/samples_per_s"])
                window_start, window_samples = time.perf_counter(), 0
            if tcfg.image_steps and step % int(tcfg.image_steps) == 0 and accelerator.is_main_process:
                pred0 = unwrapped.upscale_logits(low_res[:1].detach().float())[0, 0] > 0
                prompt0 = _prompt_u8(start[:1], end[:1], unwrapped.prompt)[0]
                _log_image(accelerator, prediction_panel(start[0], prompt0, pred0, mask[0]), step, output_dir)

            if step % int(tcfg.validation_steps) == 0 or step == max_steps:
                last_val = validate(step) or last_val
            if step_hook is not None:
                step_hook(step)
            stop_now = _any_rank(accelerator, stop.signal_name is not None)
            if step % int(tcfg.checkpointing_steps) == 0 or step == max_steps or stop_now:
                save_checkpoint(step)
            if stop_now:
                interrupted = stop.signal_name or "signal"
                log.warning("stopped by %s at step %d; resume with train.resume=latest", interrupted, step)
                break

    if interrupted is None:
        export("final")
        if not val_shards or state.best_step < 0:
            # No validation: best/ is final/.
            if accelerator.is_main_process:
                shutil.rmtree(output_dir / "best", ignore_errors=True)
                shutil.copytree(output_dir / "final", output_dir / "best")
            accelerator.wait_for_everyone()
        log.info("done at step %d: %s, %s (best step %d, val IoU %.2f)", state.step, output_dir / "final",
                 output_dir / "best", state.best_step, state.best_iou)
    total_bad = int(sum(d.get("bad_samples", 0) for d in _gather_objects(accelerator, data_state.state_dict())))
    if total_bad:
        log.warning("%d bad samples were skipped", total_bad)
    accelerator.end_training()
    return TrainResult(step=state.step, output_dir=output_dir, interrupted=interrupted, resumed_from=resumed_from,
                       val=last_val, bad_samples=total_bad)


@contextlib.contextmanager
def _closing(handle: Any) -> Iterator[None]:
    try:
        yield
    finally:
        if handle is not None:
            handle.close()


def _prompt_u8(start: torch.Tensor, end: torch.Tensor, prompt: str) -> torch.Tensor:
    from slotnet.preprocessing import prompt_uint8

    return prompt_uint8(start, end, prompt)


def _log_image(accelerator: Any, panel: np.ndarray, step: int, output_dir: Path) -> None:
    """Write the panel to tensorboard (``predictions``) and to ``images/step-{step}.png``."""
    from slotnet.imageio import write_image

    images_dir = output_dir / "images"
    images_dir.mkdir(parents=True, exist_ok=True)
    write_image(images_dir / f"step-{step:07d}.png", panel)
    try:
        tracker = accelerator.get_tracker("tensorboard", unwrap=True)
    except Exception:  # no tensorboard tracker configured
        return
    if hasattr(tracker, "add_image"):
        tracker.add_image("predictions/start|prompt|prediction|truth", panel, step, dataformats="HWC")


def _gather_objects(accelerator: Any, obj: Any) -> list[Any]:
    if accelerator.num_processes == 1:
        return [obj]
    from accelerate.utils import gather_object

    return list(gather_object([obj]))


def _any_rank(accelerator: Any, flag: bool) -> bool:
    """True on every rank when ``flag`` is True on any rank (keeps ranks in step)."""
    if accelerator.num_processes == 1:
        return flag
    value = torch.tensor([1.0 if flag else 0.0], device=accelerator.device)
    return bool(accelerator.reduce(value, "sum").item() > 0)


def _check_finite(accelerator: Any, loss: torch.Tensor, step: int, keys: list[str]) -> None:
    """Raise :class:`NonFiniteLossError` on every rank if the loss is NaN/inf on any rank."""
    local_bad = not bool(torch.isfinite(loss.detach()).all())
    if not _any_rank(accelerator, local_bad):
        return
    where = f"samples {', '.join(keys)}" if local_bad else "samples on another process"
    raise NonFiniteLossError(
        f"non-finite loss ({float(loss.detach())}) at step {step}, {where}; "
        "check the data and model.init_from, lower train.lr, or use train.mixed_precision=bf16 instead of fp16"
    )


def evaluate_loader(accelerator: Any, model: Any, loader: Any) -> dict[str, Any]:
    """Mean IoU/F1/precision/recall (%) over all images of all ranks, predictions at the input size."""
    from slotnet.metrics import METRIC_NAMES, batch_mask_scores

    sums = torch.zeros(len(METRIC_NAMES) + 1, dtype=torch.float64)
    was_training = model.training
    model.eval()
    try:
        with torch.inference_mode(), accelerator.autocast():
            for batch in loader:
                start = batch["start"].to(accelerator.device)
                end = batch["end"].to(accelerator.device)
                valid_hw = batch["valid_hw"].to(accelerator.device)
                low_res = model(*model.prepare_letterboxed(start, end, valid_hw))
                pred = (model.upscale_logits(low_res.float())[:, 0] > 0).cpu()
                scores = batch_mask_scores(pred, batch["mask"])
                for i, name in enumerate(METRIC_NAMES):
                    sums[i] += scores[name].sum()
                sums[-1] += pred.shape[0]
    finally:
        model.train(was_training)
    if accelerator.num_processes > 1:
        sums = accelerator.reduce(sums.to(accelerator.device), "sum").cpu()
    count = int(sums[-1])
    out: dict[str, Any] = {"n": count}
    for i, name in enumerate(METRIC_NAMES):
        out[name] = float(100.0 * sums[i] / count) if count else float("nan")
    return out
