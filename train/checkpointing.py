"""Checkpoints and exported models of a training run.

``<output_dir>/checkpoint-{step}/`` is what ``accelerator.save_state`` writes (optimizer, scheduler,
RNG states, :class:`TrainState`) plus, instead of accelerate's raw ``model.safetensors``, a
``model/`` folder written by :meth:`SlotNet.save_pretrained` of the unwrapped model (the diffusers
save-hook pattern: no ``module.`` prefix, the tied key left out). So a checkpoint is a model::

    slotnet predict --checkpoint runs/x/checkpoint-500/model ...
    SlotNet.from_pretrained("runs/x/checkpoint-500/model")

and ``accelerator.load_state`` reads the weights back from ``model/`` through the matching load hook
(bit-exact; an older checkpoint without ``model/`` still loads accelerate's own ``model.safetensors``).

Every folder appears atomically (:mod:`slotnet.fsutil`): a checkpoint is written by every rank as
``NAME.partial`` (a name the ranks agree on) and published when complete; an export is an
:func:`~slotnet.fsutil.atomic_directory`. An old checkpoint is renamed to ``NAME.deleting`` before
it is removed. Old checkpoints are pruned only after the new one is complete, so a failed save
leaves every earlier checkpoint in place.
"""
from __future__ import annotations

import json
import logging
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import torch

from slotnet.errors import UserError
from slotnet.fsutil import atomic_directory, atomic_write_json, publish_directory, remove_leftover_temporaries
from slotnet.model_card import CardFacts, with_validation

log = logging.getLogger("train")

CHECKPOINT_RE = re.compile(r"^checkpoint-(\d+)$")
STATE_FILE = "train_state.json"
MODEL_DIR = "model"  # checkpoint-{step}/model: a SlotNet.save_pretrained folder
PARTIAL_SUFFIX = ".partial"
DELETING_SUFFIX = ".deleting"


@dataclass
class TrainState:
    """Everything of the loop's own that a checkpoint must hold (registered for checkpointing)."""

    step: int = 0
    best_iou: float = -1.0
    best_step: int = -1  # -1: no validation score yet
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


def list_checkpoints(output_dir: Path) -> list[tuple[int, Path]]:
    """Complete ``checkpoint-{step}`` folders of a run, sorted by step (``.partial`` ones are not listed)."""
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


def _canonical(config: Any) -> str:
    return json.dumps(config.to_dict(), sort_keys=True, default=list)


@dataclass
class TrainingCard:
    """The model card of a training run's saves: its fixed facts, with the step and best validation read live."""

    base: CardFacts
    state: TrainState

    def facts(self) -> CardFacts:
        best = self.state.best_step >= 0
        return with_validation(self.base, self.state.step, self.state.best_iou if best else None,
                               self.state.best_step if best else None)


def register_model_hooks(accelerator: Any) -> None:
    """Save the model of ``save_state`` as ``model/`` (save_pretrained) and load it from there.

    The save hook takes the model's entry out of accelerate's ``weights`` so accelerate writes no
    second, raw copy (that copy is also what printed "Removed shared tensor ..." for the tied
    positional embedding at every checkpoint).
    """
    from slotnet.model import SlotNet

    def save_hook(models: list[Any], weights: list[Any], output_dir: str) -> None:
        for index in reversed(range(len(models))):
            model = accelerator.unwrap_model(models[index])
            if not isinstance(model, SlotNet):
                continue
            if accelerator.is_main_process:
                model.save_pretrained(Path(output_dir) / MODEL_DIR)
            weights.pop(index)

    def load_hook(models: list[Any], input_dir: str) -> None:
        folder = Path(input_dir) / MODEL_DIR
        if not folder.is_dir():
            return  # a checkpoint of the older layout: accelerate loads its model.safetensors
        for index in reversed(range(len(models))):
            model = accelerator.unwrap_model(models[index])
            if not isinstance(model, SlotNet):
                continue
            saved = SlotNet.from_pretrained(folder)
            if _canonical(saved.config) != _canonical(model.config):
                raise UserError(f"train.resume: {folder} holds a different model (prompt, preset or architecture) "
                                "than the model.* config of this run")
            # In place (param.copy_): the optimizer keeps pointing at the same parameters.
            model.load_state_dict(saved.state_dict(), strict=True)
            models.pop(index)

    accelerator.register_save_state_pre_hook(save_hook)
    accelerator.register_load_state_pre_hook(load_hook)


def remove_folder(path: Path) -> None:
    """Remove a checkpoint or export: first renamed (atomic: it is never listed half-deleted), then deleted."""
    if not path.exists():
        return
    doomed = path.with_name(path.name + DELETING_SUFFIX)
    if doomed.exists():
        shutil.rmtree(doomed)
    os.replace(path, doomed)
    shutil.rmtree(doomed)


def prune_checkpoints(output_dir: Path, limit: int | None, keep: Path) -> list[Path]:
    """Remove the oldest checkpoints so that at most ``limit`` remain, never ``keep`` (the one just saved).

    Called only after ``keep`` is complete, so at least ``limit`` complete checkpoints exist at
    every moment of pruning (as long as there were that many). Returns the removed folders.
    """
    if limit is None or int(limit) <= 0:
        return []
    others = [path for _, path in list_checkpoints(output_dir) if path != keep]
    doomed = others[: max(0, len(others) - (int(limit) - 1))]
    for path in doomed:
        remove_folder(path)
    return doomed


def gather_objects(accelerator: Any, obj: Any) -> list[Any]:
    """``[obj of rank 0, obj of rank 1, ...]`` on every rank."""
    if accelerator.num_processes == 1:
        return [obj]
    from accelerate.utils import gather_object

    return list(gather_object([obj]))


def save_checkpoint(accelerator: Any, output_dir: Path, step: int, state: TrainState, data_state: Any,
                    limit: int | None) -> Path:
    """Write ``checkpoint-{step}`` (every rank's data position gathered into ``state``), then prune to ``limit``.

    Collective: every rank calls it. The folder is complete when it appears under its name.
    """
    target = output_dir / f"checkpoint-{step}"
    partial = output_dir / (target.name + PARTIAL_SUFFIX)
    state.data = gather_objects(accelerator, data_state.state_dict())
    if accelerator.is_main_process and partial.exists():
        shutil.rmtree(partial)  # left by a run killed while saving
    accelerator.wait_for_everyone()
    accelerator.save_state(str(partial))
    if accelerator.is_main_process:
        atomic_write_json(partial / STATE_FILE, state.state_dict(), indent=1)
    accelerator.wait_for_everyone()  # every rank's random_states_{rank}.pkl is in place
    if accelerator.is_main_process:
        publish_directory(partial, target)
        for old in prune_checkpoints(output_dir, limit, keep=target):
            log.info("removed %s (train.checkpoints_total_limit=%s)", old, limit)
    accelerator.wait_for_everyone()
    log.info("saved %s", target)
    return target


def _remove_leftovers(target: Path) -> None:
    """Temporary folders of ``target`` that a killed run left (and the ``.partial`` of older versions)."""
    remove_leftover_temporaries(target, also=[target.with_name(target.name + PARTIAL_SUFFIX)])


def export_model(accelerator: Any, model: torch.nn.Module, target: Path,
                 json_files: Mapping[str, Any] | None = None) -> Path:
    """``model.save_pretrained`` into ``target`` (replacing it atomically) on the main process; collective.

    ``json_files`` (file name -> JSON data, e.g. ``val_scores.json``) are written into the same
    folder before it appears, so the model and its scores are published together.
    """
    if accelerator.is_main_process:
        _remove_leftovers(target)
        with atomic_directory(target) as folder:
            model.save_pretrained(folder)
            for name, data in (json_files or {}).items():
                atomic_write_json(folder / name, data, indent=1)
    accelerator.wait_for_everyone()
    return target


def copy_export(accelerator: Any, source: Path, target: Path) -> Path:
    """Copy an exported folder (``final`` -> ``best`` when there was no validation); collective."""
    if accelerator.is_main_process:
        _remove_leftovers(target)
        with atomic_directory(target) as folder:
            shutil.copytree(source, folder, dirs_exist_ok=True)
    accelerator.wait_for_everyone()
    return target
