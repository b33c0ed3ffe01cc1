"""Read SAM weights in either public layout and convert them to transformers ``SamModel`` keys.

Layouts:

* **transformers folder** (``SamModel.save_pretrained``, e.g. facebook/sam-vit-base saved locally):
  ``config.json`` (``model_type: sam``) + ``model.safetensors`` (or sharded safetensors with an
  index, or ``pytorch_model.bin``).
* **original segment-anything checkpoint** (``sam_vit_b_01ec64.pth`` ...): a ``torch.save``-d
  state dict with Meta's key names. It is read with ``torch.load(weights_only=True)``, renamed with
  the rules of transformers' ``models/sam/convert_sam_to_hf.py`` (:data:`KEYS_TO_MODIFY_MAPPING`),
  and the architecture is inferred from the tensor shapes (:func:`infer_sam_config`).

:func:`hf_to_original` is the inverse renaming (used by the tests to write a ``.pth``).
"""
from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any, Mapping

import torch

from slotnet.checkpoints import describe_keys, unwrap_state_dict
from slotnet.errors import UserError

# Verbatim from transformers/models/sam/convert_sam_to_hf.py (order matters: applied in sequence).
KEYS_TO_MODIFY_MAPPING: dict[str, str] = {
    "iou_prediction_head.layers.0": "iou_prediction_head.proj_in",
    "iou_prediction_head.layers.1": "iou_prediction_head.layers.0",
    "iou_prediction_head.layers.2": "iou_prediction_head.proj_out",
    "mask_decoder.output_upscaling.0": "mask_decoder.upscale_conv1",
    "mask_decoder.output_upscaling.1": "mask_decoder.upscale_layer_norm",
    "mask_decoder.output_upscaling.3": "mask_decoder.upscale_conv2",
    "mask_downscaling.0": "mask_embed.conv1",
    "mask_downscaling.1": "mask_embed.layer_norm1",
    "mask_downscaling.3": "mask_embed.conv2",
    "mask_downscaling.4": "mask_embed.layer_norm2",
    "mask_downscaling.6": "mask_embed.conv3",
    "point_embeddings": "point_embed",
    "pe_layer.positional_encoding_gaussian_matrix": "shared_embedding.positional_embedding",
    "image_encoder": "vision_encoder",
    "neck.0": "neck.conv1",
    "neck.1": "neck.layer_norm1",
    "neck.2": "neck.conv2",
    "neck.3": "neck.layer_norm2",
    "patch_embed.proj": "patch_embed.projection",
    ".norm": ".layer_norm",
    "blocks": "layers",
}
_HYPERNET_PATTERN = re.compile(r".*\.output_hypernetworks_mlps\.(\d+)\.layers\.(\d+).*")
_MLP_HF_PATTERN = re.compile(
    r"(.*\.(?:output_hypernetworks_mlps\.\d+|iou_prediction_head)\.)(proj_in|layers\.0|proj_out)(\..*)")
_TIED_HF = ("prompt_encoder.shared_embedding.positional_embedding", "shared_image_embedding.positional_embedding")
# Buffers of the original Sam module that the HF model does not have.
ORIGINAL_ONLY_KEYS = ("pixel_mean", "pixel_std")

# Known SAM sizes: vision hidden -> (preset name, heads). Heads cannot be read from shapes when
# use_rel_pos is off; the mask decoder always has 8 heads in every SAM release.
_KNOWN_VISION = {768: ("vit_b", 12), 1024: ("vit_l", 16), 1280: ("vit_h", 16)}
DECODER_HEADS = 8


def original_to_hf(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Meta segment-anything keys -> transformers SamModel keys (``convert_sam_to_hf.replace_keys``)."""
    converted: dict[str, torch.Tensor] = {}
    for key, value in state.items():
        if key in ORIGINAL_ONLY_KEYS:
            continue
        for old, new in KEYS_TO_MODIFY_MAPPING.items():
            if old in key:
                key = key.replace(old, new)
        match = _HYPERNET_PATTERN.match(key)
        if match:
            layer = int(match.group(2))
            key = key.replace(f"layers.{layer}", {0: "proj_in", 1: "layers.0", 2: "proj_out"}[layer])
        converted[key] = value
    if _TIED_HF[0] in converted:
        converted[_TIED_HF[1]] = converted[_TIED_HF[0]]
    return converted


def hf_to_original(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """transformers SamModel keys -> Meta segment-anything keys (inverse of :func:`original_to_hf`).

    Adds SAM's ``pixel_mean``/``pixel_std`` buffers (3,1,1) like a real ``sam_vit_*.pth``.
    """
    out: dict[str, torch.Tensor] = {}
    for key, value in state.items():
        if key == _TIED_HF[1]:
            continue  # the original has it only inside the prompt encoder
        new = key
        mlp = _MLP_HF_PATTERN.match(new)
        if mlp:
            layer = {"proj_in": "layers.0", "layers.0": "layers.1", "proj_out": "layers.2"}[mlp.group(2)]
            new = mlp.group(1) + layer + mlp.group(3)
        for hf_name, original in (
            ("mask_decoder.upscale_conv1", "mask_decoder.output_upscaling.0"),
            ("mask_decoder.upscale_layer_norm", "mask_decoder.output_upscaling.1"),
            ("mask_decoder.upscale_conv2", "mask_decoder.output_upscaling.3"),
            ("mask_embed.conv1", "mask_downscaling.0"), ("mask_embed.layer_norm1", "mask_downscaling.1"),
            ("mask_embed.conv2", "mask_downscaling.3"), ("mask_embed.layer_norm2", "mask_downscaling.4"),
            ("mask_embed.conv3", "mask_downscaling.6"),
            ("prompt_encoder.point_embed.", "prompt_encoder.point_embeddings."),
            ("shared_embedding.positional_embedding", "pe_layer.positional_encoding_gaussian_matrix"),
            ("neck.conv1", "neck.0"), ("neck.layer_norm1", "neck.1"), ("neck.conv2", "neck.2"),
            ("neck.layer_norm2", "neck.3"),
            ("patch_embed.projection", "patch_embed.proj"),
            (".layer_norm", ".norm"),
        ):
            new = new.replace(hf_name, original)
        if new.startswith("vision_encoder."):
            new = "image_encoder." + new[len("vision_encoder."):].replace("layers.", "blocks.", 1)
        out[new] = value
    out["pixel_mean"] = torch.tensor([123.675, 116.28, 103.53]).view(-1, 1, 1)
    out["pixel_std"] = torch.tensor([58.395, 57.12, 57.375]).view(-1, 1, 1)
    return out


def _count(state: Mapping[str, torch.Tensor], pattern: str) -> int:
    regex = re.compile(pattern)
    return len({m.group(1) for k in state if (m := regex.match(k))})


def _need(state: Mapping[str, torch.Tensor], key: str, source: str) -> torch.Tensor:
    if key not in state:
        raise UserError(f"{source}: key {key} is missing (not a SAM checkpoint?)")
    return state[key]


def infer_sam_config(state: Mapping[str, torch.Tensor], source: str) -> tuple[Any, str]:
    """A transformers ``SamConfig`` (and a preset name or 'custom') from HF-named tensor shapes.

    Vision: hidden/patch from the patch embedding, image size from ``pos_embed``, depth from the
    layer count, head dim from ``rel_pos_h`` (so heads = hidden / head_dim), global layers as the
    ones whose ``rel_pos_h`` spans the whole grid, window size from the others. Decoder: width,
    depth, MLP size, attention downsampling, IoU head; 8 heads (every SAM release).
    """
    from transformers import SamConfig

    patch = _need(state, "vision_encoder.patch_embed.projection.weight", source)
    hidden, patch_size = int(patch.shape[0]), int(patch.shape[-1])
    depth = _count(state, r"vision_encoder\.layers\.(\d+)\.")
    if depth == 0:
        raise UserError(f"{source}: no vision encoder layers found (not a SAM checkpoint?)")
    pos_embed = state.get("vision_encoder.pos_embed")
    grid = int(pos_embed.shape[1]) if pos_embed is not None else 64
    image_size = grid * patch_size
    use_rel_pos = "vision_encoder.layers.0.attn.rel_pos_h" in state
    global_layers: list[int] = []
    window_size = 14
    if use_rel_pos:
        head_dim = int(state["vision_encoder.layers.0.attn.rel_pos_h"].shape[1])
        heads = hidden // head_dim
        for index in range(depth):
            span = (int(state[f"vision_encoder.layers.{index}.attn.rel_pos_h"].shape[0]) + 1) // 2
            if span == grid:
                global_layers.append(index)
            else:
                window_size = span
    else:
        heads = _KNOWN_VISION.get(hidden, ("", max(1, hidden // 64)))[1]
        global_layers = [d for d in (2, 5, 8, 11) if d < depth]
    neck = _need(state, "vision_encoder.neck.conv1.weight", source)
    gaussian = _need(state, "prompt_encoder.shared_embedding.positional_embedding", source)
    vision = dict(
        hidden_size=hidden, patch_size=patch_size, image_size=image_size, num_hidden_layers=depth,
        num_attention_heads=heads, mlp_dim=int(_need(state, "vision_encoder.layers.0.mlp.lin1.weight", source).shape[0]),
        output_channels=int(neck.shape[0]), num_pos_feats=int(gaussian.shape[1]), use_abs_pos=pos_embed is not None,
        use_rel_pos=use_rel_pos, window_size=window_size, global_attn_indexes=global_layers,
        qkv_bias="vision_encoder.layers.0.attn.qkv.bias" in state, initializer_range=0.02,
    )
    decoder_width = int(_need(state, "mask_decoder.iou_token.weight", source).shape[1])
    token_to_image = _need(state, "mask_decoder.transformer.layers.0.cross_attn_token_to_image.q_proj.weight", source)
    iou_layers = 2 + _count(state, r"mask_decoder\.iou_prediction_head\.layers\.(\d+)\.")
    decoder = dict(
        hidden_size=decoder_width,
        num_hidden_layers=_count(state, r"mask_decoder\.transformer\.layers\.(\d+)\."),
        mlp_dim=int(_need(state, "mask_decoder.transformer.layers.0.mlp.lin1.weight", source).shape[0]),
        num_attention_heads=DECODER_HEADS,
        attention_downsample_rate=decoder_width // int(token_to_image.shape[0]),
        num_multimask_outputs=int(_need(state, "mask_decoder.mask_tokens.weight", source).shape[0]) - 1,
        iou_head_depth=iou_layers,
        iou_head_hidden_dim=int(_need(state, "mask_decoder.iou_prediction_head.proj_in.weight", source).shape[0]),
    )
    prompt = dict(
        hidden_size=int(_need(state, "prompt_encoder.no_mask_embed.weight", source).shape[1]),
        image_size=image_size, patch_size=patch_size,
        mask_input_channels=int(_need(state, "prompt_encoder.mask_embed.conv2.weight", source).shape[0]),
        num_point_embeddings=_count(state, r"prompt_encoder\.point_embed\.(\d+)\."),
    )
    config = SamConfig(vision_config=vision, prompt_encoder_config=prompt, mask_decoder_config=decoder)
    return config, preset_name(config)


def _read_hf_folder(folder: Path) -> tuple[Any, dict[str, torch.Tensor]]:
    from safetensors.torch import load_file
    from transformers import SamConfig

    config_path = folder / "config.json"
    try:
        data = json.loads(config_path.read_text())
    except (OSError, ValueError) as err:
        raise UserError(f"{config_path}: not a readable JSON file ({err})") from None
    if data.get("model_type") == "slotnet":
        raise UserError(f"{folder} is a Slot-Net checkpoint, not SAM weights (use it as --checkpoint)")
    if data.get("model_type") != "sam":
        raise UserError(f"{config_path}: model_type is {data.get('model_type')!r}, not 'sam'")
    try:
        config = SamConfig.from_dict(data)
    except Exception as err:  # strict config validation errors
        raise UserError(f"{config_path}: not a valid SamConfig ({err})") from None
    state: dict[str, torch.Tensor] = {}
    if (folder / "model.safetensors").is_file():
        state = load_file(str(folder / "model.safetensors"))
    elif (folder / "model.safetensors.index.json").is_file():
        index = json.loads((folder / "model.safetensors.index.json").read_text())
        for shard in sorted(set(index["weight_map"].values())):
            state.update(load_file(str(folder / shard)))
    elif (folder / "pytorch_model.bin").is_file():
        state = torch.load(folder / "pytorch_model.bin", map_location="cpu", weights_only=True)
    else:
        raise UserError(f"{folder}: no model.safetensors or pytorch_model.bin")
    state = unwrap_state_dict(state, str(folder))
    if all(k.startswith("sam.") for k in state):  # saved from a wrapper with base_model_prefix
        state = {k[4:]: v for k, v in state.items()}
    return config, state


def _read_original(path: Path) -> tuple[Any, dict[str, torch.Tensor], str]:
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # pickle / zip / weights_only errors
        raise UserError(f"{path}: cannot be read with torch.load(weights_only=True) ({str(err).splitlines()[0]})") from None
    if not isinstance(raw, Mapping):
        raise UserError(f"{path}: holds a {type(raw).__name__}, not a state dict")
    state = unwrap_state_dict(raw, str(path))
    if not any(k.startswith("image_encoder.") for k in state):
        raise UserError(f"{path}: no image_encoder.* keys (not an original segment-anything checkpoint; "
                        f"keys start with {describe_keys(sorted({k.split('.')[0] for k in state}), 4)})")
    hf_state = original_to_hf(state)
    _fill_tied(hf_state)
    config, preset = infer_sam_config(hf_state, str(path))
    return config, hf_state, preset


def _fill_tied(state: dict[str, torch.Tensor]) -> None:
    """Give both tied positional keys a value when the file holds only one of them."""
    for key, other in (_TIED_HF, _TIED_HF[::-1]):
        if key in state and other not in state:
            state[other] = state[key]


def preset_name(config: Any) -> str:
    """'vit_b' / 'vit_l' / 'vit_h' when ``config`` is that SAM architecture at 1024 px, else 'custom'."""
    known = _KNOWN_VISION.get(int(config.vision_config.hidden_size))
    if known and int(config.vision_config.image_size) == 1024 and int(config.mask_decoder_config.hidden_size) == 256:
        return known[0]
    return "custom"


def load_sam(src: str | Path) -> tuple[Any, dict[str, torch.Tensor], str]:
    """SAM weights from a transformers folder or an original ``.pth`` -> (SamConfig, HF state dict, preset).

    The state dict has SamModel keys with both tied positional keys filled.
    """
    path = Path(src)
    if path.is_dir():
        if not (path / "config.json").is_file():
            raise UserError(f"{path}: no config.json (not a transformers SAM folder)")
        config, state = _read_hf_folder(path)
        _fill_tied(state)
        preset = preset_name(config)
    elif path.is_file():
        config, state, preset = _read_original(path)
    else:
        raise UserError(f"SAM weights {path} do not exist")
    config._attn_implementation = "sdpa"
    return config, state, preset
