"""SAM key logic: Meta's segment-anything names <-> transformers ``SamModel`` names, and the architecture from shapes.

Only names and shapes live here; reading SAM files (a transformers folder or an original ``.pth``)
is :func:`slotnet.checkpoints.load_sam`.

* :func:`original_to_hf`: the renaming rules of transformers' ``models/sam/convert_sam_to_hf.py``
  (:data:`KEYS_TO_MODIFY_MAPPING`); both tied positional keys are filled.
* :func:`hf_to_original`: the inverse (used by the tests to write a ``.pth``).
* :func:`infer_sam_config`: a ``SamConfig`` from the tensor shapes of an HF-named state dict.

The original layout is ``Sam.state_dict()`` of ``segment_anything/build_sam.py``: exactly the
keys of ``sam_vit_b_01ec64.pth`` (``tests/data/sam_original_keys.json``); ``pixel_mean`` and
``pixel_std`` are non-persistent buffers there, so a release file does not hold them (some
re-saved files do: they are dropped).
"""
from __future__ import annotations

import re
from typing import Any, Mapping

import torch

from slotnet.errors import UserError
from slotnet.state_dicts import SAM_TIED_KEY, SAM_TIED_SOURCE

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
# Non-persistent buffers of the original Sam module (not in the release files; some re-saved files hold them): dropped.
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
    if SAM_TIED_KEY in converted:
        converted[SAM_TIED_SOURCE] = converted[SAM_TIED_KEY]
    return converted


def hf_to_original(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """transformers SamModel keys -> Meta segment-anything keys (inverse of :func:`original_to_hf`).

    The tied duplicate is left out: the original has the Fourier matrix only inside the prompt encoder.
    """
    out: dict[str, torch.Tensor] = {}
    for key, value in state.items():
        if key == SAM_TIED_SOURCE:
            continue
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


def preset_name(config: Any) -> str:
    """'vit_b' / 'vit_l' / 'vit_h' when ``config`` is that SAM architecture at 1024 px, else 'custom'."""
    known = _KNOWN_VISION.get(int(config.vision_config.hidden_size))
    if known and int(config.vision_config.image_size) == 1024 and int(config.mask_decoder_config.hidden_size) == 256:
        return known[0]
    return "custom"
