"""Slot-Net: SAM with the |start - end| difference image as a dense prompt.

Data flow (shapes for image size S, patch size p, embedding grid g = S/p, C = decoder width)::

    start_u8, end_u8 (B,3,H,W) --prepare_inputs--> pixel_start, pixel_prompt (B,3,S,S) float
    cat([pixel_start, pixel_prompt]) --ONE vision_encoder call--> (2B,C,g,g) -> image_emb, prompt_emb
    prompt_emb --prompt_projection (1x1 conv, identity init)--> dense prompt (B,C,g,g)
    mask_decoder(image_emb, dense prompt, no sparse prompt, single mask) --> low-res logits (B,1,4g,4g)
    --upscale, crop padding, resize--> logits (B,1,H,W) --> mask = logits > 0, score

Why a prompt projection: the start image and the prompt image share one encoder, so the image
embedding and the prompt embedding live in the same feature space and SAM's decoder simply adds
them. A 1x1 conv on the prompt branch (C*C + C parameters, 66 k for ViT-B) lets training re-weight
and mix the prompt's channels independently of the image branch - the only place where the two
roles can differ when the encoder is shared, and the only new weights when the encoder is frozen
(decoder-only fine-tuning). It is initialised to the identity with zero bias: deterministic (two
inits from the same SAM weights are identical), and at step 0 the model is exactly the paper's
"encoder output as dense prompt" design. ``prompt_projection="none"`` removes it; ``"fusion"`` adds
a start-and-prompt mix to it (:mod:`slotnet.prompt_fusion`).
"""
from __future__ import annotations

import contextlib
import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import torch
from torch import nn

from slotnet import preprocessing as prep
from slotnet import state_dicts
from slotnet.errors import UserError
from slotnet.framing import MODES as FRAMINGS  # the crops a model can be trained on
from slotnet.hub import resolve
from slotnet.model_card import CardFacts, CardSource, write_model_card
from slotnet.prediction import SlotPrediction, prediction_from_logits
from slotnet.prompt_fusion import PROMPT_PROJECTIONS, build_prompt_projection
from slotnet.state_dicts import SAM_TIED_KEY, SAM_TIED_SOURCE

PROMPT_MODES = prep.PROMPT_MODES  # built by slotnet.preprocessing.prompt_uint8 (one builder for all paths)
TRAINABLE_PARTS = ("vision_encoder", "mask_decoder", "prompt_projection")
INIT_SEED = 0  # fixed seed of the random init of a fresh (non-SAM) model: two inits are identical

# Parameters that Slot-Net never trains (single-mask output, dense prompt only). They stay frozen
# whatever the trainable parts are, so DDP needs no find_unused_parameters:
#  - the prompt encoder (points/boxes/masks are never given): no gradient at all;
#  - the IoU head (its output is unused; the score is the mean mask probability): no gradient;
#  - the Fourier positional matrix (a fixed buffer in the original SAM; HF ties it between
#    shared_image_embedding and the prompt encoder): it would get a gradient, frozen as in SAM;
#  - the hypernetwork MLPs of the multimask outputs 1..3: an all-zero gradient (sliced away), frozen
#    so weight decay does not drift them and they hold no optimiser state.
# The mask tokens 1..3 and the IoU token do get a gradient: they attend in the two-way transformer.
ALWAYS_FROZEN_PREFIXES = (
    "sam.prompt_encoder.",
    "sam.shared_image_embedding.",
    "sam.mask_decoder.iou_prediction_head.",
)

# HF ties the prompt encoder's Fourier matrix to the image-wide one (one nn.Parameter under two
# names). SlotNet.state_dict() lists it once, under _TIED_SOURCE, so no saver (save_pretrained,
# accelerate's save_state) meets two names for one storage; load_state_dict fills _TIED_KEY back in.
_TIED_KEY = "sam." + SAM_TIED_KEY
_TIED_SOURCE = "sam." + SAM_TIED_SOURCE
SINGLE_FILE_METADATA_KEY = "slotnet_config"  # the config JSON inside a single-file .safetensors export


def _sam_dicts(preset: str, image_size: int | None, patch_size: int | None, global_attention: bool | None = None,
               rel_pos: bool | None = None) -> dict[str, dict[str, Any]]:
    """Sub-config dicts (vision, prompt_encoder, mask_decoder) of a preset. ``global_attention`` True:
    every ViT layer attends globally (no windows); ``rel_pos`` False: no decomposed relative position
    bias (attention without a mask: the fast SDPA kernel). None keeps the preset's choice."""
    if preset == "tiny":
        vision: dict[str, Any] = dict(
            hidden_size=128, num_hidden_layers=4, num_attention_heads=4, mlp_dim=512, output_channels=64,
            num_pos_feats=32, image_size=256, patch_size=16, window_size=8, global_attn_indexes=[1, 3],
        )
        decoder: dict[str, Any] = dict(hidden_size=64, mlp_dim=256, num_hidden_layers=2, num_attention_heads=8,
                                       iou_head_hidden_dim=64)
    elif preset == "vit_b":
        vision = dict(hidden_size=768, num_hidden_layers=12, num_attention_heads=12, global_attn_indexes=[2, 5, 8, 11])
        decoder = {}
    elif preset == "vit_l":
        vision = dict(hidden_size=1024, num_hidden_layers=24, num_attention_heads=16, global_attn_indexes=[5, 11, 17, 23])
        decoder = {}
    elif preset == "vit_h":
        vision = dict(hidden_size=1280, num_hidden_layers=32, num_attention_heads=16, global_attn_indexes=[7, 15, 23, 31])
        decoder = {}
    else:
        raise UserError(f"model preset {preset!r} is unknown (use one of tiny, vit_b, vit_l, vit_h)")
    vision.setdefault("image_size", 1024)
    vision.setdefault("patch_size", 16)
    vision.setdefault("output_channels", 256)
    vision.setdefault("num_pos_feats", 128)
    if image_size is not None:
        vision["image_size"] = int(image_size)
    if patch_size is not None:
        vision["patch_size"] = int(patch_size)
    grid = vision["image_size"] // vision["patch_size"]
    if grid * vision["patch_size"] != vision["image_size"] or grid < 1:
        raise UserError(f"model.image_size {vision['image_size']} is not a multiple of patch_size {vision['patch_size']}")
    if global_attention:
        vision["global_attn_indexes"] = list(range(int(vision.get("num_hidden_layers", 12))))
    if rel_pos is not None:
        vision["use_rel_pos"] = bool(rel_pos)
    if "window_size" in vision:
        # Windowed layers must be distinguishable from global ones (shape inference in sam_convert).
        vision["window_size"] = max(1, min(vision["window_size"], grid // 2))
    # SAM's default 1e-10 makes random vision weights ~0 (every embedding identical); 0.02 everywhere.
    vision["initializer_range"] = 0.02
    prompt = dict(hidden_size=vision["output_channels"], image_size=vision["image_size"], patch_size=vision["patch_size"])
    decoder.setdefault("hidden_size", vision["output_channels"])
    return {"vision_config": vision, "prompt_encoder_config": prompt, "mask_decoder_config": decoder}


_GENERIC_CONFIG_KEYS = frozenset({
    "architectures", "output_hidden_states", "return_dict", "dtype", "torch_dtype", "chunk_size_feed_forward",
    "is_encoder_decoder", "id2label", "label2id", "problem_type", "_name_or_path", "output_attentions",
    "transformers_version", "model_type", "tie_word_embeddings", "scale", "image_embedding_size",
})


def _clean_sam_dict(sam_dict: dict[str, Any]) -> dict[str, Any]:
    """Keep only the architecture fields of a SamConfig dict (drop label maps, versions, derived sizes)."""
    import dataclasses

    from transformers import SamMaskDecoderConfig, SamPromptEncoderConfig, SamVisionConfig

    out: dict[str, Any] = {}
    for key, cls in (("vision_config", SamVisionConfig), ("prompt_encoder_config", SamPromptEncoderConfig),
                     ("mask_decoder_config", SamMaskDecoderConfig)):
        # Old hub configs carry generation fields (do_sample, bad_words_ids, ...): keep the class's own fields.
        own = {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else None
        sub = dict(sam_dict.get(key) or {})
        out[key] = {name: value for name, value in sub.items()
                    if name not in _GENERIC_CONFIG_KEYS and (own is None or name in own)}
    out["initializer_range"] = float(sam_dict.get("initializer_range", 0.02))
    return out


@dataclass
class SlotNetConfig:
    """What ``config.json`` of a Slot-Net checkpoint holds; ``SlotNet(config)`` rebuilds the model.

    ``sam`` is the architecture part of a transformers ``SamConfig`` as a dict (vision_config,
    prompt_encoder_config, mask_decoder_config); ``preset`` is informational once ``sam`` is set.
    """

    preset: str = "tiny"
    prompt: str = "diff"
    prompt_projection: str = "linear"
    sam: dict[str, Any] = field(default_factory=dict)
    framing: str = "none"  # the crop the model was trained on (train's data.framing): inference frames pairs alike

    def __post_init__(self) -> None:
        if self.prompt not in PROMPT_MODES:
            raise UserError(f"model.prompt {self.prompt!r} is unknown (use one of {', '.join(PROMPT_MODES)})")
        if self.prompt_projection not in PROMPT_PROJECTIONS:
            raise UserError(f"model.prompt_projection {self.prompt_projection!r} is unknown "
                            f"(use one of {', '.join(PROMPT_PROJECTIONS)})")
        if self.framing not in FRAMINGS:
            raise UserError(f"framing {self.framing!r} is unknown (use one of {', '.join(FRAMINGS)})")
        if not self.sam:
            self.sam = _sam_dicts(self.preset, None, None)

    @classmethod
    def from_preset(cls, preset: str, prompt: str = "diff", prompt_projection: str = "linear",
                    image_size: int | None = None, patch_size: int | None = None, global_attention: bool | None = None,
                    rel_pos: bool | None = None) -> "SlotNetConfig":
        """A preset (tiny 256 px, vit_b / vit_l / vit_h 1024 px); ``image_size``/``patch_size`` override
        it, ``global_attention`` / ``rel_pos`` its attention (see :func:`_sam_dicts`)."""
        return cls(preset=preset, prompt=prompt, prompt_projection=prompt_projection,
                   sam=_sam_dicts(preset, image_size, patch_size, global_attention, rel_pos))

    @classmethod
    def from_sam_config(cls, sam_config: Any, prompt: str = "diff", prompt_projection: str = "linear",
                        preset: str = "custom") -> "SlotNetConfig":
        """Wrap a transformers ``SamConfig`` (e.g. of a converted SAM checkpoint)."""
        return cls(preset=preset, prompt=prompt, prompt_projection=prompt_projection,
                   sam=_clean_sam_dict(sam_config.to_dict()))

    def sam_config(self) -> Any:
        """The transformers ``SamConfig`` (SDPA attention)."""
        from transformers import SamConfig

        config = SamConfig(**copy.deepcopy(self.sam))
        config._attn_implementation = "sdpa"
        return config

    @property
    def image_size(self) -> int:
        return int(self.sam["vision_config"].get("image_size", 1024))

    def to_dict(self) -> dict[str, Any]:
        out = {"model_type": "slotnet", "format_version": 1, "preset": self.preset, "prompt": self.prompt,
               "prompt_projection": self.prompt_projection, "sam_config": copy.deepcopy(self.sam)}
        if self.framing != "none":  # a whole-frame model's config.json stays as it was
            out["framing"] = self.framing
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config.json") -> "SlotNetConfig":
        if data.get("model_type") != "slotnet":
            raise UserError(f"{source}: model_type is {data.get('model_type')!r}, not 'slotnet' (not a Slot-Net checkpoint)")
        if not isinstance(data.get("sam_config"), dict):
            raise UserError(f"{source}: field sam_config is missing")
        return cls(preset=str(data.get("preset", "custom")), prompt=str(data.get("prompt", "diff")),
                   prompt_projection=str(data.get("prompt_projection", "linear")), sam=dict(data["sam_config"]),
                   framing=str(data.get("framing", "none")))


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """Run with a fixed CPU RNG state without disturbing the caller's global RNG."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def _autocast(device: torch.device, dtype: torch.dtype | None) -> contextlib.AbstractContextManager:
    if dtype is None or dtype == torch.float32:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=dtype)


class SlotNet(nn.Module):
    """SAM-based slot segmenter. ``forward(pixel_start, pixel_prompt) -> low-res logits (B,1,s,s)``."""

    def __init__(self, config: SlotNetConfig) -> None:
        super().__init__()
        self.card: CardSource = CardFacts()  # what save_pretrained writes into README.md (slotnet.model_card)
        from transformers import SamModel

        self.config = config
        with _seeded(INIT_SEED):  # every random init draws from a fixed seed, not the caller's RNG
            self.sam = SamModel(config.sam_config())
            channels = int(self.sam.config.mask_decoder_config.hidden_size)
            self.prompt_projection = build_prompt_projection(config.prompt_projection, channels)
        self.register_state_dict_post_hook(_drop_tied_duplicate)
        self.register_load_state_dict_pre_hook(_fill_tied_duplicate)
        self.set_trainable(["vision_encoder", "mask_decoder"])

    # ---- sizes -------------------------------------------------------------------------------
    @property
    def image_size(self) -> int:
        """S: the square side the encoder takes."""
        return int(self.sam.config.vision_config.image_size)

    @property
    def patch_size(self) -> int:
        return int(self.sam.config.vision_config.patch_size)

    @property
    def low_res_size(self) -> int:
        """s = 4 * S / patch_size: the side of the decoder's logits."""
        return 4 * self.image_size // self.patch_size

    @property
    def prompt(self) -> str:
        return self.config.prompt

    @property
    def framing(self) -> str:
        """The crop the model was trained on (``none``: whole triplets); ``FramedSlotNet(model, "auto")`` uses it."""
        return self.config.framing

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    # ---- preprocessing -----------------------------------------------------------------------
    def prepare_letterboxed(self, start_sq: torch.Tensor, end_sq: torch.Tensor,
                            valid_hw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Letterboxed uint8 (B,3,S,S) start/end + int64 (B,2) valid (h, w) -> normalised pixels (B,3,S,S) x2.

        This is the in-graph part of the preprocessing (also what the ONNX export contains).
        """
        prompt_sq = prep.prompt_uint8(start_sq, end_sq, self.config.prompt)
        return prep.normalize_uint8(start_sq, valid_hw), prep.normalize_uint8(prompt_sq, valid_hw)

    def prepare_inputs(self, start_u8: torch.Tensor, end_u8: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """uint8 (B,3,H,W) start and end -> float (B,3,S,S) pixel_start, pixel_prompt (SAM-normalised, padded).

        Both images are resized (longest side S) first; the ``diff`` prompt is then computed from
        the resized uint8 images, so this equals the ONNX graph for every input size.
        """
        if start_u8.shape != end_u8.shape:
            raise UserError(f"start is {tuple(start_u8.shape)} but end is {tuple(end_u8.shape)}: sizes differ")
        if start_u8.dtype != torch.uint8 or start_u8.ndim != 4 or start_u8.shape[1] != 3:
            raise ValueError(f"prepare_inputs wants uint8 (B,3,H,W), got {start_u8.dtype} {tuple(start_u8.shape)}")
        start_sq, valid_hw = prep.letterbox_uint8(start_u8, self.image_size)
        end_sq, _ = prep.letterbox_uint8(end_u8, self.image_size)
        valid = torch.tensor([valid_hw] * start_u8.shape[0], dtype=torch.int64, device=start_u8.device)
        return self.prepare_letterboxed(start_sq, end_sq, valid)

    def upscale_logits(self, low_res_logits: torch.Tensor) -> torch.Tensor:
        """(B,1,s,s) -> (B,1,S,S) bilinear (still padded)."""
        return prep.upscale_logits(low_res_logits, self.image_size)

    def postprocess_logits(self, low_res_logits: torch.Tensor, original_hw: tuple[int, int]) -> torch.Tensor:
        """(B,1,s,s) -> (B,1,H,W) logits at the original size (upscale, crop padding, resize)."""
        valid_hw = prep.resized_shape(original_hw[0], original_hw[1], self.image_size)
        return prep.logits_to_original(low_res_logits, valid_hw, original_hw, self.image_size)

    # ---- network -----------------------------------------------------------------------------
    def encode(self, pixel_start: torch.Tensor, pixel_prompt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,3,S,S) x2 -> image embeddings and projected prompt embeddings (B,C,g,g) x2.

        Both images go through the shared vision encoder in one batched call.
        """
        batch = pixel_start.shape[0]
        embeddings = self.sam.vision_encoder(pixel_values=torch.cat([pixel_start, pixel_prompt], dim=0)).last_hidden_state
        image_embeddings, prompt_embeddings = embeddings[:batch], embeddings[batch:]
        return image_embeddings, self.prompt_projection(prompt_embeddings, image_embeddings)

    def decode(self, image_embeddings: torch.Tensor, prompt_embeddings: torch.Tensor) -> torch.Tensor:
        """(B,C,g,g) x2 -> low-res logits (B,1,4g,4g): SAM's decoder, dense prompt only, one mask."""
        batch, channels = image_embeddings.shape[:2]
        positional = self.sam.get_image_wide_positional_embeddings().to(image_embeddings.dtype)
        masks, _iou = self.sam.mask_decoder(
            image_embeddings=image_embeddings,
            image_positional_embeddings=positional.expand(batch, -1, -1, -1),
            sparse_prompt_embeddings=image_embeddings.new_zeros(batch, 1, 0, channels),
            dense_prompt_embeddings=prompt_embeddings,
            multimask_output=False,
        )
        return masks[:, 0]  # (B,1,1,h,w) -> (B,1,h,w)

    def forward(self, pixel_start: torch.Tensor, pixel_prompt: torch.Tensor) -> torch.Tensor:
        """float (B,3,S,S) x2 -> low-resolution logits (B,1,s,s), s = 4 S / patch_size."""
        return self.decode(*self.encode(pixel_start, pixel_prompt))

    # ---- inference ---------------------------------------------------------------------------
    def predict(self, start_rgb: np.ndarray, end_rgb: np.ndarray, dtype: torch.dtype | None = None) -> SlotPrediction:
        """RGB uint8 (H,W,3) start and end of any size -> :class:`SlotPrediction` at (H, W)."""
        return self.predict_batch([start_rgb], [end_rgb], dtype=dtype)[0]

    def predict_batch(self, starts: Sequence[np.ndarray], ends: Sequence[np.ndarray],
                      dtype: torch.dtype | None = None, batch_size: int | None = None) -> list[SlotPrediction]:
        """Lists of RGB uint8 (H_i,W_i,3) -> one :class:`SlotPrediction` per pair, each at its own size.

        Pairs of one size are batched together, up to ``batch_size`` pairs per encoder call (default
        8 up to 512 px, else 1: one 1024 px ViT-B pair peaks at ~4.5 GB resident in fp32).
        ``dtype=torch.bfloat16`` runs under autocast. :class:`UserError` when a start and its end differ in size.
        """
        if batch_size is None:
            batch_size = 8 if self.image_size <= 512 else 1
        if len(starts) != len(ends):
            raise UserError(f"{len(starts)} start images but {len(ends)} end images")
        for index, (start, end) in enumerate(zip(starts, ends, strict=True)):
            for name, image in (("start", start), ("end", end)):
                if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
                    raise UserError(f"pair {index}: {name} image must be RGB uint8 (H,W,3), got {image.dtype} {image.shape}")
            if start.shape != end.shape:
                raise UserError(f"pair {index}: start is {start.shape[1]}x{start.shape[0]} "
                                f"but end is {end.shape[1]}x{end.shape[0]}")
        by_size: dict[tuple[int, int], list[int]] = {}
        for index, start in enumerate(starts):
            by_size.setdefault(tuple(start.shape[:2]), []).append(index)
        results: list[SlotPrediction | None] = [None] * len(starts)
        device = self.device
        was_training = self.training
        self.eval()
        try:
            with torch.inference_mode(), _autocast(device, dtype):
                for size, indices in by_size.items():
                    for chunk_start in range(0, len(indices), batch_size):
                        chunk = indices[chunk_start:chunk_start + batch_size]
                        start_u8 = prep.images_to_tensor([starts[i] for i in chunk], device)
                        end_u8 = prep.images_to_tensor([ends[i] for i in chunk], device)
                        low_res = self(*self.prepare_inputs(start_u8, end_u8))
                        logits = self.postprocess_logits(low_res.float(), size)[:, 0].cpu().numpy()
                        for row, index in enumerate(chunk):
                            results[index] = prediction_from_logits(logits[row])
        finally:
            self.train(was_training)
        return [r for r in results if r is not None]

    # ---- training helpers --------------------------------------------------------------------
    def set_trainable(self, parts: Sequence[str]) -> None:
        """Train exactly ``parts`` (subset of vision_encoder, mask_decoder, prompt_projection); freeze the rest.

        The prompt projection trains with the mask decoder (it is the decoder's prompt input) or
        when named. Parameters in :data:`ALWAYS_FROZEN_PREFIXES` and the unused hypernetwork MLPs
        stay frozen always.
        """
        parts = list(parts)
        unknown = [p for p in parts if p not in TRAINABLE_PARTS]
        if unknown:
            raise UserError(f"train_parts: unknown part(s) {unknown} (use {', '.join(TRAINABLE_PARTS)})")
        if "mask_decoder" in parts and "prompt_projection" not in parts:
            parts.append("prompt_projection")
        frozen = set(self.never_trained_parameter_names())
        for name, param in self.named_parameters():
            part = name.split(".")[1] if name.startswith("sam.") else name.split(".")[0]
            param.requires_grad_(part in parts and name not in frozen)

    def never_trained_parameter_names(self) -> list[str]:
        """Names of the parameters Slot-Net never trains (see ALWAYS_FROZEN_PREFIXES; both tied names listed)."""
        names = []
        used_mlp = "sam.mask_decoder.output_hypernetworks_mlps.0."
        for name, _ in self.named_parameters(remove_duplicate=False):
            if name.startswith(ALWAYS_FROZEN_PREFIXES):
                names.append(name)
            elif name.startswith("sam.mask_decoder.output_hypernetworks_mlps.") and not name.startswith(used_mlp):
                names.append(name)
        return names

    def gradient_checkpointing_enable(self) -> None:
        """Recompute the vision encoder's layers in backward (ViT-B step: 19.4 -> 8.3 GB)."""
        encoder = self.sam.vision_encoder
        # transformers 5 calls it activation_checkpointing_enable (the other name warns there); transformers 4 has only the other.
        enable = getattr(encoder, "activation_checkpointing_enable", None) or encoder.gradient_checkpointing_enable
        enable()

    # ---- checkpoints -------------------------------------------------------------------------
    def save_pretrained(self, directory: str | Path) -> Path:
        """Write ``config.json`` + ``model.safetensors`` + the model card ``README.md`` to ``directory`` (created).

        The weights are ``state_dict()``: ``sam.*`` and ``prompt_projection.*`` keys, no ``module.``
        prefix, the tied duplicate left out. Identical weights give identical bytes. The card says
        what ``self.card`` knows (base model, data, validation IoU; :mod:`slotnet.model_card`).
        """
        folder = state_dicts.write_model_folder(directory, self.config.to_dict(), self.state_dict())
        write_model_card(folder, self.config.to_dict(), self.card.facts())
        return folder

    def save_single_file(self, path: str | Path) -> Path:
        """Write one ``.safetensors`` file with the config JSON in its metadata (``from_pretrained`` reads it)."""
        return state_dicts.write_single_file(path, SINGLE_FILE_METADATA_KEY, self.config.to_dict(), self.state_dict())

    @classmethod
    def from_pretrained(cls, path: str | Path, device: str | torch.device | None = None) -> "SlotNet":
        """A folder written by :meth:`save_pretrained` (or a file of :meth:`save_single_file`), loaded strictly, in eval mode.

        ``path`` may be a hub id ``org/name[@revision]`` (:func:`slotnet.hub.resolve`). :class:`UserError`
        naming the file and field when it is not a Slot-Net checkpoint.
        """
        path = resolve(path, "checkpoint")
        if Path(path).is_file() and Path(path).suffix == ".safetensors":
            config_dict, state = state_dicts.read_single_file(path, SINGLE_FILE_METADATA_KEY, kind="Slot-Net")
            config, source = SlotNetConfig.from_dict(config_dict, source=str(path)), str(path)
        else:
            config_dict = state_dicts.read_folder_config(path, kind="Slot-Net")
            config = SlotNetConfig.from_dict(config_dict, source=str(Path(path) / state_dicts.CONFIG_NAME))
            state, source = state_dicts.read_folder_weights(path)
        model = cls(config)
        state_dicts.load_state_strict(model, state, source)
        model.eval()
        return model.to(device) if device is not None else model

    def load_sam_state_dict(self, sam_state: Mapping[str, torch.Tensor], source: str) -> None:
        """Load transformers ``SamModel`` keys (no prefix) into ``self.sam`` strictly; the prompt projection keeps its init.

        ``sam_state`` may hold both tied names (a ``SamModel.state_dict()``) or only the source one.
        """
        prefixed = {f"sam.{k}": v for k, v in sam_state.items() if k != SAM_TIED_KEY}
        if _TIED_SOURCE not in prefixed and SAM_TIED_KEY in sam_state:
            prefixed[_TIED_SOURCE] = sam_state[SAM_TIED_KEY]
        own = {k: v for k, v in self.state_dict().items() if not k.startswith("sam.")}
        state_dicts.load_state_strict(self, {**prefixed, **own}, source)
        self.eval()


def _drop_tied_duplicate(module: SlotNet, state: dict[str, Any], prefix: str, local_metadata: Any) -> None:
    """state_dict post-hook: list the tied Fourier matrix once (under its source name) while it is tied."""
    sam = module.sam
    if sam.prompt_encoder.shared_embedding.positional_embedding is sam.shared_image_embedding.positional_embedding:
        state.pop(prefix + _TIED_KEY, None)


def _fill_tied_duplicate(module: nn.Module, state: dict[str, Any], prefix: str, local_metadata: Any, strict: bool,
                         missing_keys: list[str], unexpected_keys: list[str], error_msgs: list[str]) -> None:
    """load_state_dict pre-hook: the tied name takes the source's tensor (it is the same parameter)."""
    if prefix + _TIED_KEY not in state and prefix + _TIED_SOURCE in state:
        state[prefix + _TIED_KEY] = state[prefix + _TIED_SOURCE]


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())

