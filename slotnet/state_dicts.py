"""State dicts and the files that hold them (a leaf: imports only torch, safetensors, slotnet.errors and slotnet.fsutil).

* :func:`save_safetensors` / :func:`load_safetensors` / :func:`read_safetensors_metadata`: one
  weights file, written atomically with exactly ONE metadata key. safetensors writes its metadata
  in hash-map order, so two keys would make the bytes of identical weights differ from run to run.
* :func:`write_model_folder` / :func:`read_folder_config` + :func:`read_folder_weights`: a
  ``config.json`` + ``model.safetensors`` folder; :func:`write_single_file` / :func:`read_single_file`: one ``.safetensors`` file with the
  config JSON in its metadata. The config is only a dict here: ``slotnet.model`` decides what it
  means.
* :func:`unwrap_state_dict`, :func:`load_state_strict`, :func:`describe_keys`: key hygiene
  (``{"model": ...}`` wrappers, ``module.`` / ``_orig_mod.`` prefixes, errors that name the keys).
* :data:`SAM_TIED_KEY` / :data:`SAM_TIED_SOURCE`: the one pair of tied parameters of a transformers
  ``SamModel`` (the prompt encoder's Fourier matrix IS the image-wide one).
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any, Mapping

import torch

from slotnet.errors import UserError
from slotnet.fsutil import atomic_path, atomic_write_text, read_json_object

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"

# transformers SamModel ties this parameter to SAM_TIED_SOURCE (the same nn.Parameter); the
# original segment-anything layout has only the first one (prompt_encoder.pe_layer...).
SAM_TIED_KEY = "prompt_encoder.shared_embedding.positional_embedding"
SAM_TIED_SOURCE = "shared_image_embedding.positional_embedding"


def describe_keys(keys: list[str], limit: int = 6) -> str:
    """'a, b, c and 12 more' for error messages."""
    keys = sorted(keys)
    shown = ", ".join(keys[:limit])
    return shown + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def unwrap_state_dict(state: Mapping[str, Any], source: str) -> dict[str, torch.Tensor]:
    """Strip ``{"model": ...}`` / ``{"state_dict": ...}`` wrappers and ``module.`` prefixes, with a warning."""
    entries: dict[str, Any] = dict(state)
    for wrapper in ("model", "state_dict", "model_state_dict"):
        inner = entries.get(wrapper)
        if isinstance(inner, Mapping) and not any(isinstance(v, torch.Tensor) for v in entries.values()):
            warnings.warn(f"{source}: unwrapped the state dict stored under key {wrapper!r}", stacklevel=3)
            entries = dict(inner)
            break
    tensors = {k: v for k, v in entries.items() if isinstance(v, torch.Tensor)}
    if not tensors:
        raise UserError(f"{source}: holds no tensors (not a state dict)")
    if len(tensors) != len(entries):
        warnings.warn(f"{source}: ignored non-tensor entries {describe_keys([k for k in entries if k not in tensors])}",
                      stacklevel=3)
    for prefix in ("module.", "_orig_mod."):
        if all(k.startswith(prefix) for k in tensors):
            warnings.warn(f"{source}: stripped the {prefix!r} prefix from every key", stacklevel=3)
            tensors = {k[len(prefix):]: v for k, v in tensors.items()}
    return tensors


def load_state_strict(model: torch.nn.Module, state: Mapping[str, torch.Tensor], source: str) -> None:
    """``load_state_dict`` that raises :class:`UserError` naming missing / unexpected / mis-shaped keys.

    The expected keys are ``model.state_dict()``'s, so a model whose state dict leaves a tied
    duplicate out (``SlotNet``) is loaded without it.
    """
    expected = model.state_dict()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    shape_errors = [f"{k} {tuple(state[k].shape)} vs {tuple(expected[k].shape)}"
                    for k in state if k in expected and tuple(state[k].shape) != tuple(expected[k].shape)]
    problems = []
    if missing:
        problems.append(f"missing keys {describe_keys(missing)}")
    if unexpected:
        problems.append(f"unexpected keys {describe_keys(unexpected)}")
    if shape_errors:
        problems.append(f"wrong shapes {describe_keys(shape_errors, 3)}")
    if problems:
        raise UserError(f"{source}: weights do not fit the model: {'; '.join(problems)}")
    model.load_state_dict(dict(state), strict=True)


def save_safetensors(state: Mapping[str, torch.Tensor], path: str | Path, metadata_key: str, metadata_value: str) -> Path:
    """Write contiguous CPU copies of ``state`` to ``path`` with the single metadata entry given.

    Identical tensors give identical bytes (one metadata key; safetensors sorts the tensors).
    Tensors that share storage are refused by safetensors: leave tied duplicates out first.
    """
    from safetensors.torch import save_file

    path = Path(path)
    tensors = {k: v.detach().to("cpu").contiguous() for k, v in state.items()}
    with atomic_path(path) as tmp:  # a reader never sees a half-written file
        save_file(tensors, str(tmp), metadata={metadata_key: metadata_value})
    return path


def load_safetensors(path: str | Path) -> dict[str, torch.Tensor]:
    """All tensors of a safetensors file (CPU), or :class:`UserError` naming the file."""
    from safetensors.torch import load_file

    try:
        return load_file(str(path))
    except Exception as err:  # safetensors raises its own error types
        raise UserError(f"{path}: not a readable safetensors file ({err})") from None


def read_safetensors_metadata(path: str | Path) -> dict[str, str]:
    """The metadata of a safetensors file (``{}`` when it has none)."""
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="pt") as handle:
            return dict(handle.metadata() or {})
    except Exception as err:  # safetensors' own error types
        raise UserError(f"{path}: not a readable safetensors file ({err})") from None


def write_model_folder(directory: str | Path, config: Mapping[str, Any], state: Mapping[str, torch.Tensor]) -> Path:
    """Write ``directory/config.json`` (sorted keys) and ``directory/model.safetensors``; return ``directory``."""
    directory = Path(directory)
    atomic_write_text(directory / CONFIG_NAME, json.dumps(dict(config), indent=2, sort_keys=True) + "\n")
    save_safetensors(state, directory / WEIGHTS_NAME, "format", "pt")
    return directory


def read_folder_config(directory: str | Path, kind: str) -> dict[str, Any]:
    """The ``config.json`` object of a folder written by :func:`write_model_folder`.

    :class:`UserError` (``kind`` names the expected model, e.g. "Slot-Net") when the folder or
    ``config.json`` is missing, or ``config.json`` is not a JSON object. Its fields are the caller's.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise UserError(f"checkpoint {directory} is not a folder")
    config_path = directory / CONFIG_NAME
    if not config_path.is_file():
        raise UserError(f"checkpoint {directory}: no {CONFIG_NAME} (not a {kind} checkpoint)")
    return read_json_object(config_path)


def read_folder_weights(directory: str | Path) -> tuple[dict[str, torch.Tensor], str]:
    """(state dict, weights path) of ``directory/model.safetensors``, unwrapped (see :func:`unwrap_state_dict`)."""
    weights = Path(directory) / WEIGHTS_NAME
    if not weights.is_file():
        raise UserError(f"checkpoint {directory}: no {WEIGHTS_NAME}")
    return unwrap_state_dict(load_safetensors(weights), str(weights)), str(weights)


def write_single_file(path: str | Path, metadata_key: str, config: Mapping[str, Any],
                      state: Mapping[str, torch.Tensor]) -> Path:
    """One safetensors file with the config JSON (sorted keys) as its only metadata entry."""
    return save_safetensors(state, path, metadata_key, json.dumps(dict(config), sort_keys=True))


def read_single_file(path: str | Path, metadata_key: str, kind: str) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """(config dict, state dict) of a file written by :func:`write_single_file` (``kind``: for errors)."""
    metadata = read_safetensors_metadata(path)
    if metadata_key not in metadata:
        raise UserError(f"{path}: metadata field {metadata_key} is missing (not a {kind} export)")
    try:
        config = json.loads(metadata[metadata_key])
    except ValueError as err:
        raise UserError(f"{path}: metadata field {metadata_key} is not valid JSON ({err})") from None
    if not isinstance(config, dict):
        raise UserError(f"{path}: metadata field {metadata_key} is not a JSON object")
    return config, load_safetensors(path)
