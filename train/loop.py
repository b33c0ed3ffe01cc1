"""The Slot-Net training loop on accelerate: iteration based, exactly resumable.

One optimizer step = ``train.gradient_accumulation_steps`` micro-batches of ``train.batch_size``
samples on every process. The parts, each usable on its own:

* :func:`train.setup.setup_run`: config checks, accelerator, model (random tiny preset, SAM weights
  or a Slot-Net folder; everything but ``model.train_parts`` frozen by ``SlotNet.set_trainable``, so
  DDP needs no ``find_unused_parameters``), AdamW with warmup + cosine/constant LR, resume, data;
* :func:`train_step`: one optimizer step (micro-batches, clipping, scheduler, step counters);
* :func:`log_step` / :func:`log_prediction_image`: scalars to tensorboard, an image panel;
* :func:`validate_and_keep_best` (:mod:`train.validation`): the val-split IoU / F1 that
  ``slotnet evaluate`` gives, the best by IoU exported to ``best/``;
* :func:`train.checkpointing.save_checkpoint`: ``checkpoint-{step}`` every ``train.checkpointing_steps``
  and at the last step (model as ``model/``, optimizer, scheduler, RNG, every rank's data position),
  then pruned to ``train.checkpoints_total_limit``; :func:`finish`: ``final/`` (and ``best/``).

SIGINT/SIGTERM: the current step finishes, a checkpoint is written, the run exits (ranks agree on the
step through an all-reduce, so they stay in step). A non-finite loss stops with
:class:`NonFiniteLossError` naming the step and the sample keys.
"""
from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, TextIO

import numpy as np
import torch

from slotnet.config import Config
from slotnet.errors import UserError
from train.checkpointing import copy_export, export_model, gather_objects, save_checkpoint
from train.losses import changed_negatives, mask_loss
from train.setup import TrainingRun, lr_lambda, setup_run
from train.validation import scores_line, validate

log = logging.getLogger("train")

__all__ = ["NonFiniteLossError", "StepOutput", "StopFlag", "TrainResult", "finish", "log_prediction_image", "log_step",
           "lr_lambda", "prediction_panel", "run_training", "train_step", "validate_and_keep_best"]


class NonFiniteLossError(UserError):
    """The loss became NaN or infinite (usually a too-high ``train.lr`` or fp16 overflow)."""


@dataclass
class TrainResult:
    step: int
    output_dir: Path
    interrupted: str | None = None  # "SIGINT" | "SIGTERM" when stopped by a signal
    resumed_from: str | None = None
    val: dict[str, Any] | None = None
    bad_samples: int = 0


@dataclass
class StepOutput:
    """What one optimizer step leaves for logging.

    ``losses``: loss / dice / bce, mean over the micro-batches of this process. ``low_res``: the last
    micro-batch's logits (B, 1, s, s), detached; ``batch``: that micro-batch (uint8 start/end
    (B, 3, S, S), bool mask (B, S, S), keys, ...).
    """

    step: int
    losses: dict[str, float]
    low_res: torch.Tensor
    batch: dict[str, Any]


# --------------------------------------------------------------------------------------------------
# one step
# --------------------------------------------------------------------------------------------------


def _any_rank(accelerator: Any, flag: bool) -> bool:
    """True on every rank when ``flag`` is True on any rank (keeps ranks in step)."""
    if accelerator.num_processes == 1:
        return flag
    value = torch.tensor([1.0 if flag else 0.0], device=accelerator.device)
    return bool(accelerator.reduce(value, "sum").item() > 0)


def check_finite(accelerator: Any, loss: torch.Tensor, step: int, keys: list[str]) -> None:
    """Raise :class:`NonFiniteLossError` on every rank if the loss is NaN/inf on any rank."""
    local_bad = not bool(torch.isfinite(loss.detach()).all())
    if not _any_rank(accelerator, local_bad):
        return
    where = f"samples {', '.join(keys)}" if local_bad else "samples on another process"
    raise NonFiniteLossError(
        f"non-finite loss ({float(loss.detach())}) at step {step}, {where}; "
        "check the data and model.init_from, lower train.lr, or use train.mixed_precision=bf16 instead of fp16"
    )


def train_step(run: TrainingRun, keys_file: TextIO | None = None) -> StepOutput:
    """One optimizer step: ``accumulation`` micro-batches from ``run.batches``, clip, step, scheduler.

    Advances ``run.state`` (step, samples_seen) and ``run.data_state`` (the data position).
    ``keys_file`` gets one line per micro-batch: ``step index key key ...`` (``train.record_keys``).
    """
    accelerator, model, unwrapped = run.accelerator, run.model, run.unwrapped
    tcfg, loss = run.settings.train, run.settings.loss
    model.train()
    sums = {"loss": 0.0, "dice": 0.0, "bce": 0.0}
    low_res: torch.Tensor | None = None
    negative_weight = loss.negative_weight_at(run.state.step + 1)
    batch: dict[str, Any] = {}
    for _micro in range(run.accumulation):
        batch = next(run.batches)
        run.data_state.consume(batch)
        if keys_file is not None:
            keys_file.write(f"{run.state.step + 1} {batch['index']} {' '.join(batch['keys'])}\n")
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
                low_res, mask, image_size=unwrapped.image_size, resolution=loss.resolution,
                dice_weight=loss.dice_weight, bce_weight=loss.bce_weight, dice_eps=loss.dice_eps,
                negatives=changed_negatives(start, end, mask) if negative_weight > 0 else None,
                negative_weight=negative_weight,
            )
            check_finite(accelerator, losses["loss"], run.state.step + 1, batch["keys"])
            accelerator.backward(losses["loss"])
            if accelerator.sync_gradients and tcfg.max_grad_norm:
                accelerator.clip_grad_norm_(run.trainable, tcfg.max_grad_norm)
            run.optimizer.step()
            run.optimizer.zero_grad(set_to_none=True)
        for name in sums:
            sums[name] += float(losses[name].detach()) / run.accumulation
    assert low_res is not None
    run.scheduler.step()
    run.state.step += 1
    run.state.samples_seen += tcfg.batch_size * run.accumulation * accelerator.num_processes
    return StepOutput(run.state.step, sums, low_res.detach(), batch)


# --------------------------------------------------------------------------------------------------
# logging
# --------------------------------------------------------------------------------------------------


def log_step(run: TrainingRun, out: StepOutput, samples_per_s: float) -> dict[str, float]:
    """Scalars of a step (means over ranks) to the trackers and the log; returns them."""
    from slotnet.metrics import batch_mask_scores

    accelerator = run.accelerator
    with torch.no_grad():
        pred = run.unwrapped.upscale_logits(out.low_res.float())[:, 0] > 0
        train_iou = float(batch_mask_scores(pred.cpu(), out.batch["mask"])["iou"].mean()) * 100
    reduced = accelerator.reduce(
        torch.tensor([out.losses["loss"], out.losses["dice"], out.losses["bce"], train_iou], device=accelerator.device), "mean"
    )
    scalars = {
        "train/loss": float(reduced[0]), "train/dice": float(reduced[1]), "train/bce": float(reduced[2]),
        "train/iou": float(reduced[3]), "train/lr": float(run.scheduler.get_last_lr()[0]),
        "train/samples_per_s": samples_per_s, "data/bad_samples": float(run.data_state.bad_samples),
    }
    accelerator.log(scalars, step=out.step)
    log.info("step %d/%d loss %.4f (dice %.4f bce %.4f) IoU %.1f lr %.2e %.1f samples/s",
             out.step, run.max_steps, scalars["train/loss"], scalars["train/dice"], scalars["train/bce"],
             scalars["train/iou"], scalars["train/lr"], scalars["train/samples_per_s"])
    return scalars


PANEL_COLUMNS = ("start", "prompt", "prediction", "ground truth")


def prediction_panel(start: torch.Tensor, prompt: torch.Tensor, pred: torch.Tensor, gt: torch.Tensor) -> np.ndarray:
    """One named row ``start | prompt | prediction | ground truth`` (:func:`slotnet.sheet.render_grid`).

    ``start``/``prompt`` uint8 (3, S, S); ``pred``/``gt`` bool (S, S) (drawn white on black). Each
    image is drawn 1:1 in a cell of side ``S + 2 * GUTTER_PX``: uint8 (HEADER_PX + C, 4 * C, 3).
    """
    from slotnet.sheet import GUTTER_PX, render_grid

    images = [start.permute(1, 2, 0).cpu().numpy(), prompt.permute(1, 2, 0).cpu().numpy(),
              pred.cpu().numpy().astype(bool), gt.cpu().numpy().astype(bool)]
    cell = max(image.shape[0] for image in images) + 2 * GUTTER_PX
    return render_grid([images], cell=cell, columns=PANEL_COLUMNS)


def log_prediction_image(run: TrainingRun, out: StepOutput) -> Path:
    """The first sample of the step as a panel: ``images/step-{step}.png`` and tensorboard ``predictions``."""
    from slotnet.imageio import write_image
    from slotnet.preprocessing import prompt_uint8

    batch = out.batch
    pred0 = run.unwrapped.upscale_logits(out.low_res[:1].float())[0, 0] > 0
    prompt0 = prompt_uint8(batch["start"][:1], batch["end"][:1], run.unwrapped.prompt)[0]
    panel = prediction_panel(batch["start"][0], prompt0, pred0, batch["mask"][0])
    images_dir = run.output_dir / "images"
    images_dir.mkdir(parents=True, exist_ok=True)
    path = images_dir / f"step-{out.step:07d}.png"
    write_image(path, panel)
    if "tensorboard" in (run.log_with or "").split(","):
        tracker = run.accelerator.get_tracker("tensorboard", unwrap=True)
        tracker.add_image("predictions/start|prompt|prediction|truth", panel, out.step, dataformats="HWC")
    return path


# --------------------------------------------------------------------------------------------------
# validation, exports
# --------------------------------------------------------------------------------------------------


def validate_and_keep_best(run: TrainingRun, step: int) -> dict[str, Any] | None:
    """Validate (every rank), log, and export ``best/`` when the IoU beats the best so far; None without val data."""
    if run.val_data is None:
        return None
    accelerator = run.accelerator

    def reduce_sum(tensor: torch.Tensor) -> torch.Tensor:
        return accelerator.reduce(tensor.to(accelerator.device), "sum").cpu()

    scores = validate(run.unwrapped, run.val_data, accelerator.process_index, accelerator.num_processes,
                      reduce_sum if accelerator.num_processes > 1 else None)
    if scores["skipped"]:
        log.warning("validation at step %d skipped %d bad samples", step, scores["skipped"])
    if scores["n"] == 0:
        log.warning("validation at step %d could score no sample", step)
        return None
    log.info("step %d validation: %s", step, scores_line(scores))
    accelerator.log({"val/iou": scores["iou"], "val/f1": scores["f1"]}, step=step)
    if scores["iou"] > run.state.best_iou:
        run.state.best_iou, run.state.best_step = float(scores["iou"]), step
        export_model(accelerator, run.unwrapped, run.output_dir / "best", {"val_scores.json": {"step": step, **scores}})
    return scores


def finish(run: TrainingRun) -> None:
    """``final/`` = the last model; ``best/`` = the best validated one, or a copy of ``final/`` without validation."""
    output_dir, state = run.output_dir, run.state
    export_model(run.accelerator, run.unwrapped, output_dir / "final")
    if state.best_step < 0:
        copy_export(run.accelerator, output_dir / "final", output_dir / "best")
        why = run.no_val_reason or "validation scored no sample"
        log.info("done at step %d: %s; no validation score (%s), so %s is a copy of final/",
                 state.step, output_dir / "final", why, output_dir / "best")
    else:
        log.info("done at step %d: %s; best validation IoU %.2f at step %d in %s",
                 state.step, output_dir / "final", state.best_iou, state.best_step, output_dir / "best")


# --------------------------------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------------------------------


class StopFlag:
    """Set by SIGINT/SIGTERM; the loop checks it after every step (handlers restored on exit)."""

    def __init__(self) -> None:
        self.signal_name: str | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> "StopFlag":
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.signal_name = signal.Signals(signum).name
        log.warning("%s received: finishing this step, then saving a checkpoint", self.signal_name)

    def __exit__(self, *exc: Any) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


@contextlib.contextmanager
def _keys_file(run: TrainingRun) -> Iterator[TextIO | None]:
    if not run.settings.train.record_keys:
        yield None
        return
    folder = run.output_dir / "keys"
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"rank-{run.accelerator.process_index}.txt", "a", buffering=1) as handle:
        yield handle


def _due(step: int, every: int, last: int) -> bool:
    return step % every == 0 or step == last


def run_training(cfg: Config, step_hook: Callable[[int], None] | None = None) -> TrainResult:
    """Train Slot-Net as ``cfg`` says (see module doc). ``step_hook(step)`` runs after each step (tests)."""
    run = setup_run(cfg)
    try:  # the output_dir lock and the step bar are given back however the run ends
        tcfg, accelerator, state = run.settings.train, run.accelerator, run.state
        last_val: dict[str, Any] | None = None
        interrupted: str | None = None
        window_start, window_samples = time.perf_counter(), 0
        with StopFlag() as stop, _keys_file(run) as keys_file:
            while state.step < run.max_steps:
                before = state.samples_seen
                out = train_step(run, keys_file)
                run.advance(out.losses)
                step = out.step
                window_samples += state.samples_seen - before
                if _due(step, tcfg.log_steps, run.max_steps):
                    log_step(run, out, window_samples / max(time.perf_counter() - window_start, 1e-9))
                    window_start, window_samples = time.perf_counter(), 0
                if tcfg.image_steps and step % tcfg.image_steps == 0 and accelerator.is_main_process:
                    log_prediction_image(run, out)
                if _due(step, tcfg.validation_steps, run.max_steps):
                    last_val = validate_and_keep_best(run, step) or last_val
                if step_hook is not None:
                    step_hook(step)
                stop_now = _any_rank(accelerator, stop.signal_name is not None)
                if _due(step, tcfg.checkpointing_steps, run.max_steps) or stop_now:
                    save_checkpoint(accelerator, run.output_dir, step, state, run.data_state, tcfg.checkpoints_total_limit)
                if stop_now:
                    interrupted = stop.signal_name or "signal"
                    log.warning("stopped by %s at step %d; resume with train.resume=latest", interrupted, step)
                    break
        if interrupted is None:
            finish(run)
        total_bad = int(sum(d.get("bad_samples", 0) for d in gather_objects(accelerator, run.data_state.state_dict())))
        if total_bad:
            log.warning("%d bad samples were skipped", total_bad)
        accelerator.end_training()
    finally:
        run.release()
    return TrainResult(step=state.step, output_dir=run.output_dir, interrupted=interrupted, resumed_from=run.resumed_from,
                       val=last_val, bad_samples=total_bad)
