"""SAM checkpoints on disk, and a Slot-Net started from them.

Slot-Net starts from SAM weights in either public layout:

* **transformers folder** (``SamModel.save_pretrained``, e.g. facebook/sam-vit-base saved locally):
  ``config.json`` (``model_type: sam``) + ``model.safetensors`` (or sharded safetensors with an
  index, or ``pytorch_model.bin``).
* **original segment-anything checkpoint** (``sam_vit_b_01ec64.pth`` ...): a ``torch.save``-d
  state dict with Meta's key names, read with ``torch.load(weights_only=True)`` and renamed by
  :mod:`slotnet.sam_convert`, which also infers the architecture from the tensor shapes.

Both give the same :class:`~slotnet.model.SlotNet` (same config, same tensors, same checkpoint
bytes). A Slot-Net's own folder (``config.json`` + ``model.safetensors``) is
``SlotNet.save_pretrained`` / ``SlotNet.from_pretrained``.

Imports go one way: this module imports ``model``, ``sam_convert`` and ``state_dicts``; none of
them imports it.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import torch

from slotnet.errors import UserError
from slotnet.hub import resolve
from slotnet.model import SlotNet, SlotNetConfig
from slotnet.sam_convert import infer_sam_config, original_to_hf, preset_name
from slotnet.state_dicts import (
    CONFIG_NAME,
    SAM_TIED_KEY,
    SAM_TIED_SOURCE,
    WEIGHTS_NAME,
    describe_keys,
    load_safetensors,
    read_folder_config,
    unwrap_state_dict,
)


def slotnet_from_sam(src: str | Path, prompt: str = "diff", prompt_projection: str = "linear") -> SlotNet:
    """A :class:`SlotNet` (eval mode) whose SAM part is the weights at ``src``: a transformers folder, a ``.pth``,
    or a hub id of a transformers SAM repository (``facebook/sam-vit-base[@revision]``, :mod:`slotnet.hub`).

    The prompt projection keeps its deterministic identity init. :class:`UserError` naming the
    file and key when ``src`` is not SAM weights or they do not fit the inferred architecture.
    """
    sam_config, sam_state, preset = load_sam(src)
    config = SlotNetConfig.from_sam_config(sam_config, prompt=prompt, prompt_projection=prompt_projection, preset=preset)
    model = SlotNet(config)
    model.load_sam_state_dict(sam_state, str(src))
    return model


def load_sam(src: str | Path) -> tuple[Any, dict[str, torch.Tensor], str]:
    """SAM weights from a transformers folder or an original ``.pth`` -> (SamConfig, HF state dict, preset).

    The state dict has ``SamModel`` keys with both tied positional keys filled (so a
    ``SamModel`` loads it strictly); the preset is 'vit_b' / 'vit_l' / 'vit_h' or 'custom'.
    """
    path = Path(resolve(src, "SAM weights"))
    if path.is_dir():
        config, state = _read_hf_folder(path)
        preset = preset_name(config)
    elif path.is_file():
        config, state, preset = _read_original(path)
    else:
        raise UserError(f"SAM weights {path} do not exist")
    _fill_tied(state)
    config._attn_implementation = "sdpa"
    return config, state, preset


def _read_hf_folder(folder: Path) -> tuple[Any, dict[str, torch.Tensor]]:
    from transformers import SamConfig

    data = read_folder_config(folder, kind="transformers SAM")
    config_path = folder / CONFIG_NAME
    if data.get("model_type") == "slotnet":
        raise UserError(f"{folder} is a Slot-Net checkpoint, not SAM weights (use it as --checkpoint)")
    if data.get("model_type") != "sam":
        raise UserError(f"{config_path}: model_type is {data.get('model_type')!r}, not 'sam'")
    try:
        config = SamConfig.from_dict(data)
    except Exception as err:  # strict config validation errors
        raise UserError(f"{config_path}: not a valid SamConfig ({err})") from None
    state: dict[str, torch.Tensor] = {}
    index_path = folder / "model.safetensors.index.json"
    if (folder / WEIGHTS_NAME).is_file():
        state = load_safetensors(folder / WEIGHTS_NAME)
    elif index_path.is_file():
        try:
            shards = sorted(set(json.loads(index_path.read_text())["weight_map"].values()))
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            raise UserError(f"{index_path}: not a safetensors index (field weight_map: {err})") from None
        for shard in shards:
            state.update(load_safetensors(folder / shard))
    elif (folder / "pytorch_model.bin").is_file():
        state = _torch_load(folder / "pytorch_model.bin")
    else:
        raise UserError(f"{folder}: no {WEIGHTS_NAME} or pytorch_model.bin")
    state = unwrap_state_dict(state, str(folder))
    if all(k.startswith("sam.") for k in state):  # saved from a wrapper with base_model_prefix
        state = {k[4:]: v for k, v in state.items()}
    return config, state


def _read_original(path: Path) -> tuple[Any, dict[str, torch.Tensor], str]:
    state = unwrap_state_dict(_torch_load(path), str(path))
    if not any(k.startswith("image_encoder.") for k in state):
        raise UserError(f"{path}: no image_encoder.* keys (not an original segment-anything checkpoint; "
                        f"keys start with {describe_keys(sorted({k.split('.')[0] for k in state}), 4)})")
    hf_state = original_to_hf(state)
    config, preset = infer_sam_config(hf_state, str(path))
    return config, hf_state, preset


def _torch_load(path: Path) -> Mapping[str, Any]:
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # pickle / zip / weights_only errors
        raise UserError(f"{path}: cannot be read with torch.load(weights_only=True) ({str(err).splitlines()[0]})") from None
    if not isinstance(raw, Mapping):
        raise UserError(f"{path}: holds a {type(raw).__name__}, not a state dict")
    return raw


def _fill_tied(state: dict[str, torch.Tensor]) -> None:
    """Give both tied positional keys a value when the file holds only one of them (HF saves drop one)."""
    for key, other in ((SAM_TIED_KEY, SAM_TIED_SOURCE), (SAM_TIED_SOURCE, SAM_TIED_KEY)):
        if key in state and other not in state:
            state[other] = state[key]
