"""Tiny random-weight generative models, built from configs and saved with ``save_pretrained``.

The generative datagen backends are tested on these folders through the same
``from_pretrained(local_dir)`` code path users hit with real weights. Nothing is downloaded:
the CLIP tokenizers come from a ``vocab.json`` + ``merges.txt`` written here, the Llama tokenizer
is a byte-level BPE trained offline with ``tokenizers``.

Every builder takes a target folder and returns it; ``build_all(root)`` builds everything
(about 2 s on 2 CPU cores). Sizes follow /work/shared/STACK_FACTS.md:

* UNet ``projection_class_embeddings_input_dim`` = 6 * ``addition_time_embed_dim`` + text projection dim,
  ``cross_attention_dim`` = sum of the two text encoders' hidden sizes;
* VAE ``force_upcast=False``; pipelines saved with ``add_watermarker=False``;
* ControlNets with ``in_channels=4`` and one ``conditioning_embedding_out_channels`` entry per VAE level.
"""
from __future__ import annotations

import json
from pathlib import Path

import torch

# --- sizes shared by all the SDXL-family parts --------------------------------------------------
TEXT_HIDDEN = 16  # each CLIP text encoder; the UNet cross-attention dim is the sum (32)
TEXT_PROJECTION = 16
TIME_EMBED_DIM = 4
VAE_CHANNELS = (8, 16, 16)  # three levels: vae_scale_factor 4 (128 px canvas -> 32 px latents)
UNET_CHANNELS = (16, 32)
CLIP_VOCAB_SIZE = 600  # >= 2 * 256 byte symbols + specials


def _bytes_to_unicode() -> dict[int, str]:
    """GPT-2 / CLIP byte -> printable unicode mapping (the byte-level BPE alphabet)."""
    printable = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), ord("ÿ") + 1))
    codes = printable[:]
    extra = 0
    for b in range(256):
        if b not in printable:
            printable.append(b)
            codes.append(256 + extra)
            extra += 1
    return dict(zip(printable, (chr(c) for c in codes), strict=True))


def write_clip_tokenizer(folder: str | Path) -> Path:
    """Write a CLIP tokenizer (vocab.json + merges.txt) of byte symbols and a few merges."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    symbols = sorted(set(_bytes_to_unicode().values()))
    vocab: dict[str, int] = {}
    for s in symbols:
        vocab[s] = len(vocab)
    for s in symbols:
        vocab[s + "</w>"] = len(vocab)
    merges = ["t h", "th e</w>", "a n", "o n</w>", "i n", "e r"]
    for merge in merges:
        vocab.setdefault(merge.replace(" ", ""), len(vocab))
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    assert len(vocab) <= CLIP_VOCAB_SIZE
    (folder / "vocab.json").write_text(json.dumps(vocab))
    (folder / "merges.txt").write_text("#version: 0.2\n" + "\n".join(merges) + "\n")
    from transformers import CLIPTokenizer

    tokenizer = CLIPTokenizer(str(folder / "vocab.json"), str(folder / "merges.txt"), model_max_length=77)
    tokenizer.save_pretrained(folder)
    return folder


def _text_encoders() -> tuple[torch.nn.Module, torch.nn.Module]:
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTextModelWithProjection

    cfg = CLIPTextConfig(
        bos_token_id=CLIP_VOCAB_SIZE - 2, eos_token_id=CLIP_VOCAB_SIZE - 1, pad_token_id=CLIP_VOCAB_SIZE - 1,
        hidden_size=TEXT_HIDDEN, intermediate_size=32, num_attention_heads=2, num_hidden_layers=2,
        vocab_size=CLIP_VOCAB_SIZE, projection_dim=TEXT_PROJECTION, hidden_act="gelu",
    )
    torch.manual_seed(1)
    return CLIPTextModel(cfg), CLIPTextModelWithProjection(cfg)


def _unet_kwargs() -> dict:
    return dict(
        block_out_channels=UNET_CHANNELS, layers_per_block=1,
        down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"), attention_head_dim=(2, 4),
        use_linear_projection=True, addition_embed_type="text_time", addition_time_embed_dim=TIME_EMBED_DIM,
        transformer_layers_per_block=(1, 1), projection_class_embeddings_input_dim=6 * TIME_EMBED_DIM + TEXT_PROJECTION,
        cross_attention_dim=2 * TEXT_HIDDEN, norm_num_groups=8,
    )


def _vae() -> torch.nn.Module:
    from diffusers import AutoencoderKL

    torch.manual_seed(2)
    return AutoencoderKL(
        block_out_channels=VAE_CHANNELS, in_channels=3, out_channels=3,
        down_block_types=["DownEncoderBlock2D"] * len(VAE_CHANNELS), up_block_types=["UpDecoderBlock2D"] * len(VAE_CHANNELS),
        latent_channels=4, norm_num_groups=8, sample_size=64, force_upcast=False,
    )


def _scheduler():  # a diffusers scheduler
    from diffusers import EulerDiscreteScheduler

    return EulerDiscreteScheduler(beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear",
                                  timestep_spacing="leading", steps_offset=1)


def _sdxl_components(folder: Path, in_channels: int) -> dict:
    from diffusers import UNet2DConditionModel
    from transformers import CLIPTokenizer

    tok_dir = write_clip_tokenizer(folder / "_clip_tokenizer")
    tokenizer = CLIPTokenizer.from_pretrained(tok_dir)
    torch.manual_seed(0)
    unet = UNet2DConditionModel(in_channels=in_channels, out_channels=4, sample_size=32,
                                up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"), **_unet_kwargs())
    text_encoder, text_encoder_2 = _text_encoders()
    return dict(unet=unet, vae=_vae(), scheduler=_scheduler(), text_encoder=text_encoder, text_encoder_2=text_encoder_2,
                tokenizer=tokenizer, tokenizer_2=tokenizer)


def build_sdxl_inpaint(folder: str | Path) -> Path:
    """A StableDiffusionXLInpaintPipeline folder with a 9-channel UNet (removal.model, outpaint.refine_model)."""
    from diffusers import StableDiffusionXLInpaintPipeline

    folder = Path(folder)
    pipe = StableDiffusionXLInpaintPipeline(**_sdxl_components(folder, in_channels=9), requires_aesthetics_score=False,
                                            force_zeros_for_empty_prompt=True, add_watermarker=False)
    pipe.save_pretrained(folder)
    return folder


def build_sdxl_base(folder: str | Path) -> Path:
    """A StableDiffusionXLPipeline folder (outpaint.model, pass 1 of the outpainter)."""
    from diffusers import StableDiffusionXLPipeline

    folder = Path(folder)
    pipe = StableDiffusionXLPipeline(**_sdxl_components(folder, in_channels=4), force_zeros_for_empty_prompt=True,
                                     add_watermarker=False)
    pipe.save_pretrained(folder)
    return folder


def build_controlnet(folder: str | Path, seed: int = 3) -> Path:
    """An SDXL ControlNetModel folder (both the inpaint and the depth ControlNet have this shape)."""
    from diffusers import ControlNetModel

    folder = Path(folder)
    torch.manual_seed(seed)
    controlnet = ControlNetModel(in_channels=4, conditioning_embedding_out_channels=(8,) * len(VAE_CHANNELS), **_unet_kwargs())
    controlnet.save_pretrained(folder)
    return folder


def build_zoedepth(folder: str | Path) -> Path:
    """A ZoeDepthForDepthEstimation folder with a 4-layer BEiT backbone and its image processor (64 px)."""
    from transformers import BeitConfig, ZoeDepthConfig, ZoeDepthForDepthEstimation
    from transformers.models.zoedepth.image_processing_pil_zoedepth import ZoeDepthImageProcessorPil

    folder = Path(folder)
    backbone = BeitConfig(
        image_size=64, patch_size=16, num_channels=3, hidden_size=32, num_hidden_layers=4, num_attention_heads=2,
        intermediate_size=37, use_relative_position_bias=True, reshape_hidden_states=False,
        out_features=["stage1", "stage2", "stage3", "stage4"],
    )
    cfg = ZoeDepthConfig(
        backbone_config=backbone, backbone_hidden_size=32, fusion_hidden_size=16, neck_hidden_sizes=[8, 16, 32, 32],
        reassemble_factors=[4, 2, 1, 0.5], bottleneck_features=16, num_relative_features=8, bin_embedding_dim=8,
        num_attractors=[4, 4, 2, 1], bin_configurations=[{"n_bins": 8, "min_depth": 0.001, "max_depth": 10.0}],
    )
    torch.manual_seed(4)
    ZoeDepthForDepthEstimation(cfg).save_pretrained(folder)
    ZoeDepthImageProcessorPil(size={"height": 64, "width": 64}, keep_aspect_ratio=True, ensure_multiple_of=16).save_pretrained(folder)
    return folder


LLAMA_CHAT_TEMPLATE = (
    "{% for message in messages %}<|{{ message['role'] }}|>{{ message['content'] }}<|end|>{% endfor %}"
    "{% if add_generation_prompt %}<|assistant|>{% endif %}"
)
LLAMA_SPECIALS = ["<s>", "</s>", "<pad>", "<|system|>", "<|user|>", "<|assistant|>", "<|end|>"]


def build_llama_tokenizer(folder: str | Path, extra_tokens: list[str] | None = None):
    """Train a byte-level BPE offline and wrap it in a PreTrainedTokenizerFast with a chat template."""
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import PreTrainedTokenizerFast

    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    corpus = [
        'Return JSON with exactly the keys "top", "bottom", "style", "objects", "background".',
        "a photo of a mug on a coaster on a wooden kitchen table, soft daylight, cups and plates",
        '{"top": "a mug", "bottom": "a coaster", "style": "photo", "objects": "plates", "background": "kitchen"}',
    ] * 20
    trainer = trainers.BpeTrainer(vocab_size=400, special_tokens=LLAMA_SPECIALS,
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet())
    tok.train_from_iterator(corpus, trainer)
    fast = PreTrainedTokenizerFast(tokenizer_object=tok, bos_token="<s>", eos_token="</s>", pad_token="<pad>")
    fast.add_special_tokens({"additional_special_tokens": LLAMA_SPECIALS[3:]})
    if extra_tokens:
        fast.add_tokens(extra_tokens)
    fast.chat_template = LLAMA_CHAT_TEMPLATE
    fast.save_pretrained(folder)
    return fast


def build_llama(folder: str | Path, forced_replies: list[str] | None = None) -> Path:
    """A tiny LlamaForCausalLM + tokenizer folder (prompts.model).

    With ``forced_replies`` each reply is added to the vocabulary as ONE token and the weights are
    set so the model is a bigram machine: after any other token it emits one of the replies (equal
    logits: sampling picks one by the seed), after a reply EOS. Generation is then controlled
    while still running the real ``generate`` + chat-template + decode path. Without it the
    weights are random (garbage output).
    """
    from transformers import LlamaConfig, LlamaForCausalLM

    folder = Path(folder)
    tokenizer = build_llama_tokenizer(folder, forced_replies)
    cfg = LlamaConfig(
        vocab_size=len(tokenizer), hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=4,
        num_key_value_heads=2, max_position_embeddings=2048, bos_token_id=tokenizer.bos_token_id,
        eos_token_id=tokenizer.eos_token_id, pad_token_id=tokenizer.pad_token_id, tie_word_embeddings=False,
    )
    torch.manual_seed(5)
    model = LlamaForCausalLM(cfg)
    if forced_replies:
        reply_ids = [tokenizer.convert_tokens_to_ids(r) for r in forced_replies]
        with torch.no_grad():
            for layer in model.model.layers:  # residual branches off: the last hidden state is the token's embedding
                layer.self_attn.o_proj.weight.zero_()
                layer.mlp.down_proj.weight.zero_()
            other, reply = torch.zeros(cfg.hidden_size), torch.zeros(cfg.hidden_size)
            other[0], reply[1] = 1.0, 1.0
            model.model.embed_tokens.weight.copy_(other.expand_as(model.model.embed_tokens.weight))
            model.lm_head.weight.zero_()
            for reply_id in reply_ids:
                model.model.embed_tokens.weight[reply_id] = reply
                model.lm_head.weight[reply_id] = other * 10.0  # after any other token: a reply
            model.lm_head.weight[tokenizer.eos_token_id] = reply * 10.0  # after the reply: EOS
    model.save_pretrained(folder)
    return folder


def build_all(root: str | Path) -> dict[str, Path]:
    """Build every tiny model under ``root``; returns {name: folder}."""
    root = Path(root)
    return {
        "inpaint": build_sdxl_inpaint(root / "sdxl_inpaint"),
        "base": build_sdxl_base(root / "sdxl_base"),
        "cn_inpaint": build_controlnet(root / "cn_inpaint", seed=3),
        "cn_depth": build_controlnet(root / "cn_depth", seed=6),
        "zoe": build_zoedepth(root / "zoedepth"),
        "llama": build_llama(root / "llama"),
    }


# --- pytest fixtures (registered for every test by tests/conftest.py) ----
GOOD_SCENE = {"top": "mug", "bottom": "coaster", "style": "photo, morning light",
              "objects": "a white ceramic mug on a cork coaster", "background": "a wooden kitchen table"}
BAD_SCENE = {"top": "mug"}  # valid JSON, wrong keys: parse_scene rejects it


def _cached_build(root: Path, name: str, builder) -> Path:  # a builder callable
    """Build once per session: several test modules import the same fixtures (each gets its own
    fixture instance), so the folder on disk, with a done-marker, is the cache."""
    import fcntl

    root.mkdir(parents=True, exist_ok=True)
    folder = root / name
    with open(root / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (folder / ".done").exists():
            builder(folder)
            (folder / ".done").write_text("ok")
    return folder


try:
    import pytest
except ImportError:  # tiny_models is also used by benchmarks/
    pytest = None  # type: ignore[assignment]

if pytest is not None:

    @pytest.fixture(scope="session")
    def tiny_models(tmp_path_factory: "pytest.TempPathFactory") -> dict[str, Path]:
        """{inpaint, base, cn_inpaint, cn_depth, zoe, llama} tiny model folders, built once per session."""
        root = tmp_path_factory.getbasetemp() / "gen_tiny_models"
        return {name: _cached_build(root, name, builder) for name, builder in (
            ("inpaint", build_sdxl_inpaint), ("base", build_sdxl_base),
            ("cn_inpaint", lambda f: build_controlnet(f, seed=3)), ("cn_depth", lambda f: build_controlnet(f, seed=6)),
            ("zoe", build_zoedepth), ("llama", build_llama),
        )}

    @pytest.fixture(scope="session")
    def forced_llama(tmp_path_factory: "pytest.TempPathFactory") -> Path:
        """A Llama folder that can only answer BAD_SCENE or GOOD_SCENE (as JSON), chosen by sampling."""
        root = tmp_path_factory.getbasetemp() / "gen_tiny_models"
        replies = [json.dumps(BAD_SCENE), json.dumps(GOOD_SCENE)]
        return _cached_build(root, "llama_forced", lambda f: build_llama(f, forced_replies=replies))

    @pytest.fixture(scope="module", autouse=False)
    def torch_one_thread():  # a generator fixture
        """Tiny models are overhead-bound: one intra-op thread is 5-30x faster than two fighting
        other processes for 2 shared cores (measured: 0.3 s vs 2-12 s per 128 px outpaint)."""
        import torch

        before = torch.get_num_threads()
        torch.set_num_threads(1)
        yield
        torch.set_num_threads(before)
