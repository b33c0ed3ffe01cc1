"""Slot-Net checkpoint folders: ``config.json`` + ``model.safetensors``.

``config.json`` holds ``model_type: slotnet``, the prompt mode, the prompt projection, the preset
name and the full SAM architecture (``sam_config``), so :func:`load_slotnet` rebuilds the same
model. ``model.safetensors`` holds ``SlotNet.state_dict()`` keys (``sam.*``, ``prompt_projection.*``)
with no ``module.`` prefix; the tied key ``sam.prompt_encoder.shared_embedding.positional_embedding``
is left out (it is the same tensor as ``sam.shared_image_embedding.positional_embedding``).
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import torch

from slotnet.errors import UserError

if TYPE_CHECKING:
    from slotnet.model import SlotNet

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"


def describe_keys(keys: list[str], limit: int = 6) -> str:
    """'a, b, c and 12 more' for error messages."""
    keys = sorted(keys)
    shown = ", ".join(keys[:limit])
    return shown + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def unwrap_state_dict(state: Mapping[str, object], source: str) -> dict[str, torch.Tensor]:
    """Strip ``{"model": ...}`` / ``{"state_dict": ...}`` wrappers and ``module.`` prefixes, with a warning."""
    state = dict(state)
    for wrapper in ("model", "state_dict", "model_state_dict"):
        if wrapper in state and isinstance(state[wrapper], Mapping) and not any(
                isinstance(v, torch.Tensor) for v in state.values()):
            warnings.warn(f"{source}: unwrapped the state dict stored under key {wrapper!r}", stacklevel=3)
            state = dict(state[wrapper])  # type: ignore[arg-type]
            break
    tensors = {k: v for k, v in state.items() if isinstance(v, torch.Tensor)}
    if not tensors:
        raise UserError(f"{source}: holds no tensors (not a state dict)")
    if len(tensors) != len(state):
        warnings.warn(f"{source}: ignored non-tensor entries {describe_keys([k for k in state if k not in tensors])}",
                      stacklevel=3)
    for prefix in ("module.", "_orig_mod."):
        if all(k.startswith(prefix) for k in tensors):
            warnings.warn(f"{source}: stripped the {prefix!r} prefix from every key", stacklevel=3)
            tensors = {k[len(prefix):]: v for k, v in tensors.items()}
    return tensors


def is_slotnet_dir(directory: str | Path) -> bool:
    """True when ``directory/config.json`` says ``model_type: slotnet``."""
    path = Path(directory) / CONFIG_NAME
    try:
        return json.loads(path.read_text()).get("model_type") == "slotnet"
    except (OSError, ValueError, AttributeError):
        return False


def save_slotnet(model: "SlotNet", directory: str | Path) -> Path:
    """Write ``model``'s config and weights (contiguous CPU tensors) to ``directory``."""
    from safetensors.torch import save_file

    from slotnet.model import TIED_KEY

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().to("cpu").contiguous() for k, v in model.state_dict().items() if k != TIED_KEY}
    (directory / CONFIG_NAME).write_text(json.dumps(model.config.to_dict(), indent=2, sort_keys=True) + "\n")
    tmp = directory / (WEIGHTS_NAME + ".tmp")
    # ONE metadata key: safetensors writes metadata in hash-map order, so two keys would make the
    # bytes of identical weights differ from run to run (the model type lives in config.json).
    save_file(state, str(tmp), metadata={"format": "pt"})
    tmp.replace(directory / WEIGHTS_NAME)
    return directory


def read_slotnet_config(directory: str | Path) -> "object":
    """The :class:`SlotNetConfig` of a checkpoint folder, or :class:`UserError` naming what is wrong."""
    from slotnet.model import SlotNetConfig

    directory = Path(directory)
    if not directory.is_dir():
        raise UserError(f"checkpoint {directory} is not a folder")
    config_path = directory / CONFIG_NAME
    if not config_path.is_file():
        raise UserError(f"checkpoint {directory}: no {CONFIG_NAME} (not a Slot-Net checkpoint)")
    try:
        data = json.loads(config_path.read_text())
    except ValueError as err:
        raise UserError(f"{config_path}: not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise UserError(f"{config_path}: not a JSON object")
    return SlotNetConfig.from_dict(data, source=str(config_path))


def load_state_strict(model: torch.nn.Module, state: Mapping[str, torch.Tensor], source: str,
                      allowed_missing: tuple[str, ...] = ()) -> None:
    """``load_state_dict`` that raises :class:`UserError` naming missing / unexpected / mis-shaped keys."""
    expected = model.state_dict()
    missing = [k for k in expected if k not in state and k not in allowed_missing]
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
    model.load_state_dict(dict(state), strict=False)


def load_slotnet(directory: str | Path, device: str | torch.device | None = None) -> "SlotNet":
    """Rebuild a :class:`SlotNet` from a checkpoint folder (or an exported ``.safetensors`` file), strictly."""
    from safetensors.torch import load_file

    from slotnet.model import TIED_KEY, SlotNet

    if Path(directory).is_file() and Path(directory).suffix == ".safetensors":
        from slotnet.export import load_safetensors_export  # a single-file `slotnet export --format safetensors`

        model = load_safetensors_export(directory)
        return model.to(device) if device is not None else model
    config = read_slotnet_config(directory)
    weights = Path(directory) / WEIGHTS_NAME
    if not weights.is_file():
        raise UserError(f"checkpoint {directory}: no {WEIGHTS_NAME}")
    try:
        state = load_file(str(weights))
    except Exception as err:  # safetensors raises its own error types
        raise UserError(f"{weights}: not a readable safetensors file ({err})") from None
    state = unwrap_state_dict(state, str(weights))
    model = SlotNet(config)  # type: ignore[arg-type]
    load_state_strict(model, state, str(weights), allowed_missing=(TIED_KEY,))
    model.eval()
    if device is not None:
        model.to(device)
    return model


def load_sam_weights(model: "SlotNet", sam_state: Mapping[str, torch.Tensor], source: str) -> None:
    """Load SamModel keys (no prefix) into ``model.sam`` strictly; Slot-Net's own layers keep their init."""
    from slotnet.model import TIED_KEY

    prefixed = {f"sam.{k}": v for k, v in sam_state.items()}
    own = {k: v for k, v in model.state_dict().items() if not k.startswith("sam.")}
    load_state_strict(model, {**prefixed, **own}, source, allowed_missing=(TIED_KEY,))
    model.eval()
