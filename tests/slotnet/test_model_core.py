"""Slot-Net model: preprocessing, forward, predict, trainable parts, save/load (tiny 64 px configs)."""
from __future__ import annotations

import json
import logging

import cv2
import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from slotnet import preprocessing as prep
from slotnet.errors import UserError
from slotnet.imageio import gray_difference
from slotnet.model import SlotNet, SlotNetConfig, prediction_from_logits
from slotnet.state_dicts import SAM_TIED_KEY, SAM_TIED_SOURCE, read_safetensors_metadata
from tests.helpers.arrays import batch_tensor


def boost_logits(model: SlotNet, target_std: float = 3.0) -> SlotNet:
    """Scale the used hypernetwork MLP's last layer so random-weight logits are O(1), not ~1e-4.

    The logits are linear in that layer's weight and bias, so this is an exact rescale.
    """
    start, end = _pair(seed=0, hw=(64, 64))
    with torch.no_grad():
        low_res = model(*model.prepare_inputs(batch_tensor(start), batch_tensor(end)))
        factor = target_std / float(low_res.std())
        last = model.sam.mask_decoder.output_hypernetworks_mlps[0].proj_out
        last.weight.mul_(factor)
        last.bias.mul_(factor)
    return model


def _pair(seed: int, hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Random start RGB uint8 (H,W,3) and an end with a changed rectangle."""
    rng = np.random.default_rng(seed)
    start = rng.integers(0, 256, (*hw, 3), dtype=np.uint8)
    end = start.copy()
    end[hw[0] // 4: hw[0] // 2, hw[1] // 4: hw[1] // 2] = rng.integers(0, 256, 3, dtype=np.uint8)
    return start, end


@pytest.fixture(scope="module")
def model() -> SlotNet:
    return boost_logits(SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8)).eval())


# ---- preprocessing ------------------------------------------------------------------------------

def test_resized_shape_is_sams_rounding() -> None:
    assert prep.resized_shape(480, 640, 1024) == (768, 1024)
    assert prep.resized_shape(50, 70, 64) == (46, 64)  # 50 * 64/70 = 45.71 -> 46
    assert prep.resized_shape(70, 50, 64) == (64, 46)
    assert prep.resized_shape(64, 64, 64) == (64, 64)


def test_gray_matches_cv2_bit_for_bit() -> None:
    image = np.random.default_rng(1).integers(0, 256, (37, 53, 3), dtype=np.uint8)
    gray = prep.gray_uint8(batch_tensor(image))[0, 0].numpy()
    assert np.array_equal(gray, cv2.cvtColor(image, cv2.COLOR_RGB2GRAY))
    other = np.random.default_rng(2).integers(0, 256, (37, 53, 3), dtype=np.uint8)
    diff = prep.gray_difference_uint8(batch_tensor(image), batch_tensor(other))[0].numpy()
    assert diff.shape == (3, 37, 53) and np.array_equal(diff[2], gray_difference(image, other))


def test_normalize_hand_values_and_zero_padding() -> None:
    images = torch.zeros(1, 3, 4, 4, dtype=torch.uint8)
    images[0, 0] = 255
    pixels = prep.normalize_uint8(images, torch.tensor([[2, 3]]))
    assert pixels[0, 0, 0, 0].item() == pytest.approx((255 - 123.675) / 58.395, abs=1e-6)
    assert pixels[0, 1, 1, 2].item() == pytest.approx(-116.28 / 57.12, abs=1e-6)
    assert torch.all(pixels[:, :, 2:, :] == 0) and torch.all(pixels[:, :, :, 3:] == 0)


def test_prepare_inputs_diff_and_end_prompts(model: SlotNet) -> None:
    start, end = _pair(seed=2, hw=(50, 70))
    pixel_start, pixel_prompt = model.prepare_inputs(batch_tensor(start), batch_tensor(start))
    assert pixel_start.shape == pixel_prompt.shape == (1, 3, 64, 64)
    # start == end: the diff prompt is gray 0 everywhere -> -mean/std in the valid 46x64 region, 0 in the padding
    expected = torch.tensor([-123.675 / 58.395, -116.28 / 57.12, -103.53 / 57.375]).view(3, 1, 1)
    assert torch.allclose(pixel_prompt[0, :, :46, :], expected.expand(3, 46, 64), atol=1e-6)
    assert torch.all(pixel_prompt[0, :, 46:, :] == 0) and torch.all(pixel_start[0, :, 46:, :] == 0)
    end_model = SlotNet(SlotNetConfig.from_preset("tiny", prompt="end", image_size=64, patch_size=8))
    _, end_prompt = end_model.prepare_inputs(batch_tensor(start), batch_tensor(end))
    end_pixels, _ = end_model.prepare_inputs(batch_tensor(end), batch_tensor(end))
    assert torch.equal(end_prompt, end_pixels)


def test_logits_to_original_crops_padding_then_resizes() -> None:
    logits = torch.zeros(1, 1, 64, 64)
    logits[..., :46, :] = 5.0  # valid region of a 50x70 input; the padding rows hold -5
    logits[..., 46:, :] = -5.0
    out = prep.logits_to_original(logits, (46, 64), (50, 70), 64)
    assert out.shape == (1, 1, 50, 70) and torch.allclose(out, torch.full_like(out, 5.0), atol=1e-5)


def test_prediction_score_is_mean_probability_in_mask() -> None:
    prediction = prediction_from_logits(np.array([[0.0, 2.0], [-1.0, 2.0]], dtype=np.float32))
    assert prediction.mask.tolist() == [[False, True], [False, True]]
    assert prediction.score == pytest.approx(1 / (1 + np.exp(-2.0)))
    assert prediction_from_logits(np.full((3, 3), -1.0, dtype=np.float32)).score == 0.0


# ---- model --------------------------------------------------------------------------------------

def test_forward_shapes_and_one_batched_encoder_call(model: SlotNet) -> None:
    calls: list[int] = []
    handle = model.sam.vision_encoder.register_forward_pre_hook(
        lambda mod, args, kwargs: calls.append(int(kwargs["pixel_values"].shape[0])), with_kwargs=True)
    try:
        pixels = torch.randn(3, 3, 64, 64)
        low_res = model(pixels, pixels)
    finally:
        handle.remove()
    assert calls == [6]  # start and prompt of 3 samples in ONE call
    assert low_res.shape == (3, 1, model.low_res_size, model.low_res_size) == (3, 1, 32, 32)
    assert model.upscale_logits(low_res).shape == (3, 1, 64, 64)


def test_prompt_changes_the_output(model: SlotNet) -> None:
    start, end = _pair(seed=3, hw=(64, 64))
    with torch.no_grad():
        same = model(*model.prepare_inputs(batch_tensor(start), batch_tensor(start)))
        changed = model(*model.prepare_inputs(batch_tensor(start), batch_tensor(end)))
    assert float((same - changed).abs().max()) > 1e-3


@pytest.mark.parametrize("hw", [(50, 70), (33, 20), (64, 64), (97, 128)])
def test_predict_returns_mask_at_input_size(model: SlotNet, hw: tuple[int, int]) -> None:
    start, end = _pair(seed=4, hw=hw)
    prediction = model.predict(start, end)
    assert prediction.mask.shape == hw and prediction.mask.dtype == bool
    assert prediction.logits.shape == hw
    assert 0 < prediction.mask.mean() < 1  # boosted random weights give a non-trivial mask
    assert 0.5 < prediction.score <= 1.0
    assert np.array_equal(prediction.mask, prediction.logits > 0)


def test_predict_batch_equals_single_predictions(model: SlotNet) -> None:
    pairs = [_pair(seed=5, hw=(50, 70)), _pair(seed=6, hw=(40, 40)), _pair(seed=7, hw=(50, 70))]
    batch = model.predict_batch([p[0] for p in pairs], [p[1] for p in pairs], batch_size=2)
    for (start, end), prediction in zip(pairs, batch, strict=True):
        single = model.predict(start, end)
        assert np.allclose(single.logits, prediction.logits, atol=1e-5)
        assert prediction.score == pytest.approx(single.score, abs=1e-5)


def test_predict_rejects_mismatched_sizes(model: SlotNet) -> None:
    with pytest.raises(UserError, match="start is 70x50 but end is 60x50"):
        model.predict(np.zeros((50, 70, 3), np.uint8), np.zeros((50, 60, 3), np.uint8))


def test_bf16_predict_agrees_with_fp32(model: SlotNet) -> None:
    start, end = _pair(seed=8, hw=(64, 64))
    fp32 = model.predict(start, end)
    bf16 = model.predict(start, end, dtype=torch.bfloat16)
    assert bf16.mask.shape == (64, 64)
    assert (fp32.mask == bf16.mask).mean() > 0.9


def test_set_trainable_freezes_parts_and_no_trainable_param_lacks_a_gradient(model: SlotNet) -> None:
    model.set_trainable(["mask_decoder"])
    try:
        assert not any(p.requires_grad for p in model.sam.vision_encoder.parameters())
        assert model.prompt_projection.weight.requires_grad  # trains with the decoder
        model.set_trainable(["vision_encoder", "mask_decoder"])
        model.zero_grad(set_to_none=True)
        pixels = torch.randn(2, 3, 64, 64)
        model(pixels, pixels.flip(-1)).sum().backward()
        trainable = {n for n, p in model.named_parameters() if p.requires_grad}
        assert all(p.grad is not None for n, p in model.named_parameters() if n in trainable)  # DDP-safe
        # Every parameter that gets no (or an all-zero) gradient is frozen, and vice versa except the
        # Fourier positional matrix, frozen on purpose (a fixed buffer in the original SAM).
        for p in model.parameters():
            p.requires_grad_(True)
        model.zero_grad(set_to_none=True)
        model(pixels, pixels.flip(-1)).sum().backward()
        dead = {n for n, p in model.named_parameters() if p.grad is None or not p.grad.any()}
        frozen = set(model.never_trained_parameter_names()) - {
            "sam.shared_image_embedding.positional_embedding", "sam.prompt_encoder.shared_embedding.positional_embedding"}
        assert dead == frozen
        assert "sam.mask_decoder.iou_prediction_head.proj_in.weight" in dead
        assert "sam.mask_decoder.output_hypernetworks_mlps.3.proj_out.weight" in dead
        assert "sam.mask_decoder.output_hypernetworks_mlps.0.proj_out.weight" not in dead
    finally:
        model.set_trainable(["vision_encoder", "mask_decoder"])
        model.zero_grad(set_to_none=True)
    with pytest.raises(UserError, match="unknown part"):
        model.set_trainable(["image_encoder"])


def test_two_inits_are_identical_and_leave_the_global_rng_alone() -> None:
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    first = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8))
    assert torch.equal(torch.rand(3), expected)
    second = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8))
    for (name, a), (_, b) in zip(first.state_dict().items(), second.state_dict().items(), strict=True):
        assert torch.equal(a, b), name
    eye = torch.eye(64).view(64, 64, 1, 1)
    assert torch.equal(first.prompt_projection.weight, eye) and not first.prompt_projection.bias.any()


def test_save_load_gives_identical_logits(model: SlotNet, tmp_path) -> None:
    model.save_pretrained(tmp_path / "ckpt")
    config = json.loads((tmp_path / "ckpt" / "config.json").read_text())
    assert (config["model_type"], config["prompt"], config["preset"]) == ("slotnet", "diff", "tiny")
    assert config["sam_config"]["vision_config"]["image_size"] == 64
    loaded = SlotNet.from_pretrained(tmp_path / "ckpt")
    start, end = _pair(seed=9, hw=(64, 64))
    inputs = model.prepare_inputs(batch_tensor(start), batch_tensor(end))
    with torch.no_grad():
        assert torch.equal(model(*inputs), loaded(*inputs))
    keys = load_file(str(tmp_path / "ckpt" / "model.safetensors")).keys()
    assert not any(k.startswith("module.") for k in keys) and "prompt_projection.weight" in keys
    assert keys == model.state_dict().keys()


def test_identical_weights_give_identical_bytes(model: SlotNet, tmp_path) -> None:
    model.save_pretrained(tmp_path / "a")
    SlotNet.from_pretrained(tmp_path / "a").save_pretrained(tmp_path / "b")
    for name in ("config.json", "model.safetensors", "README.md"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["README.md", "config.json", "model.safetensors"]  # no .tmp
    metadata = read_safetensors_metadata(tmp_path / "a" / "model.safetensors")
    assert metadata == {"format": "pt"}  # ONE key: two would be written in hash order (bytes differ run to run)


def test_state_dict_lists_the_tied_positional_matrix_once(model: SlotNet) -> None:
    """SAM's two tied names are one parameter: state_dict() has it once, load_state_dict(strict) fills the other."""
    tied, source = f"sam.{SAM_TIED_KEY}", f"sam.{SAM_TIED_SOURCE}"
    assert model.sam.prompt_encoder.shared_embedding.positional_embedding is model.sam.shared_image_embedding.positional_embedding
    state = model.state_dict()
    assert source in state and tied not in state
    assert len({t.untyped_storage().data_ptr() for t in state.values()}) == len(state)  # no two names share storage
    # also under a wrapper's prefix (DDP's `module.`), which is what accelerate's save_state sees
    wrapper = torch.nn.ModuleDict({"module": model})
    wrapped = wrapper.state_dict()
    assert f"module.{source}" in wrapped and f"module.{tied}" not in wrapped
    other = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8))
    torch.nn.ModuleDict({"module": other}).load_state_dict(wrapped, strict=True)
    assert torch.equal(other.sam.prompt_encoder.shared_embedding.positional_embedding, state[source])
    assert other.sam.prompt_encoder.shared_embedding.positional_embedding is other.sam.shared_image_embedding.positional_embedding
    # untied on purpose (two parameters): both names are kept, nothing is lost
    untied = other.sam.prompt_encoder.shared_embedding
    untied.positional_embedding = torch.nn.Parameter(untied.positional_embedding.detach() + 1)
    assert torch.equal(other.state_dict()[tied], state[source] + 1)


def test_accelerate_save_finds_no_sharedbatch_tensor(model: SlotNet, tmp_path, caplog) -> None:
    """accelerate's safetensors save printed "Removed shared tensor ..." for the tied matrix at every checkpoint."""
    from accelerate import PartialState
    from accelerate.utils import save

    PartialState()  # accelerate's logger needs it; reset below so later tests start without accelerate state
    try:
        with caplog.at_level(logging.WARNING):
            save(model.state_dict(), tmp_path / "raw.safetensors", safe_serialization=True)
    finally:
        PartialState._reset_state()
    assert "shared tensor" not in caplog.text
    raw = load_file(str(tmp_path / "raw.safetensors"))
    assert raw.keys() == model.state_dict().keys()
    reference = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8))
    reference.load_state_dict(raw, strict=True)
    assert all(torch.equal(v, model.state_dict()[k]) for k, v in reference.state_dict().items())


def test_end_prompt_and_no_projection_round_trip(tmp_path) -> None:
    model = SlotNet(SlotNetConfig.from_preset("tiny", prompt="end", prompt_projection="none", image_size=64,
                                              patch_size=8))
    model.save_pretrained(tmp_path / "c")
    loaded = SlotNet.from_pretrained(tmp_path / "c")
    assert loaded.config.prompt == "end" and loaded.config.prompt_projection == "none"
    assert not any(k.startswith("prompt_projection") for k in loaded.state_dict())


def test_from_pretrained_rejects_folders_that_are_not_slotnet(tmp_path) -> None:
    with pytest.raises(UserError, match="no config.json"):
        SlotNet.from_pretrained(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({"model_type": "sam"}))
    with pytest.raises(UserError, match="model_type is 'sam', not 'slotnet'"):
        SlotNet.from_pretrained(tmp_path)


def test_unknown_preset_and_prompt_are_user_errors() -> None:
    with pytest.raises(UserError, match="preset 'vit_x'"):
        SlotNetConfig.from_preset("vit_x")
    with pytest.raises(UserError, match="model.prompt 'start'"):
        SlotNetConfig.from_preset("tiny", prompt="start")


def test_vit_b_preset_is_sams_architecture() -> None:
    sam = SlotNetConfig.from_preset("vit_b").sam_config()
    assert (sam.vision_config.hidden_size, sam.vision_config.num_hidden_layers, sam.vision_config.image_size) == (
        768, 12, 1024)
    assert list(sam.vision_config.global_attn_indexes) == [2, 5, 8, 11]
    assert sam.mask_decoder_config.hidden_size == 256 and sam.prompt_encoder_config.image_embedding_size == 64


def test_gradient_checkpointing_gives_the_same_gradients() -> None:
    grads = []
    for checkpointing in (False, True):
        model = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8)).train()
        if checkpointing:
            model.gradient_checkpointing_enable()
        pixels = torch.randn(2, 3, 64, 64, generator=torch.Generator().manual_seed(0))
        model(pixels, pixels.flip(-1)).sum().backward()
        grads.append(model.sam.vision_encoder.layers[0].attn.qkv.weight.grad.clone())
    assert model.sam.vision_encoder.gradient_checkpointing
    assert grads[0].abs().max() > 0 and torch.allclose(grads[0], grads[1], atol=1e-8, rtol=1e-4)
