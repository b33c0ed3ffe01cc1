"""Prompt modes: the one prompt builder (slotnet.preprocessing.prompt_uint8) on hand-computed pixels,
and checkpoints of every mode that round-trip to identical logits."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from slotnet import preprocessing as prep
from slotnet.errors import UserError
from slotnet.model import PROMPT_MODES, SlotNet, SlotNetConfig
from tests.helpers.arrays import batch_tensor

# 2 x 2 RGB pixels: unchanged; a colour change; black -> white; white -> black.
START = np.array([[[10, 20, 30], [100, 100, 100]], [[0, 0, 0], [255, 255, 255]]], np.uint8)
END = np.array([[[10, 20, 30], [50, 150, 100]], [[255, 255, 255], [0, 0, 0]]], np.uint8)


def test_signed_prompt_on_a_hand_computed_2x2() -> None:
    out = prep.prompt_uint8(batch_tensor(START), batch_tensor(END), "signed")[0].permute(1, 2, 0).numpy()
    # 128 + floor((end - start) / 2) per channel: d = 0 -> 128; (-50, 50, 0) -> (103, 153, 128);
    # +255 -> 255; -255 -> 0.
    assert out.dtype == np.uint8
    assert out.tolist() == [[[128, 128, 128], [103, 153, 128]], [[255, 255, 255], [0, 0, 0]]]


def test_diff_end_prompt_on_a_hand_computed_2x2() -> None:
    out = prep.prompt_uint8(batch_tensor(START), batch_tensor(END), "diff_end")[0].permute(1, 2, 0).numpy()
    # gray = (9798 R + 19235 G + 3735 B + 16384) >> 15: (10, 20, 30) -> 611114 >> 15 = 18;
    # (100, 100, 100) -> 100; (50, 150, 100) -> 3765034 >> 15 = 114; black 0, white 255.
    # Channels [|gray start - gray end|, gray end, gray start].
    assert out.tolist() == [[[0, 18, 18], [14, 114, 100]], [[255, 255, 0], [255, 0, 255]]]


def test_the_paper_prompt_is_unchanged() -> None:
    out = prep.prompt_uint8(batch_tensor(START), batch_tensor(END), "diff")[0].numpy()
    assert out.tolist() == [[[0, 14], [255, 255]]] * 3


def test_unknown_prompt_is_one_user_error_naming_the_choices() -> None:
    with pytest.raises(UserError, match="model.prompt 'sign' is unknown .*signed.*diff_end"):
        SlotNetConfig.from_preset("tiny", prompt="sign")
    assert {"diff", "end", "signed", "diff_end"} <= set(PROMPT_MODES)


@pytest.mark.parametrize("prompt", ["signed", "diff_end"])
def test_new_prompt_modes_save_load_identical_logits(prompt: str, tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    start = rng.integers(0, 256, (40, 56, 3), dtype=np.uint8)
    end = start.copy()
    end[8:20, 10:30] = rng.integers(0, 256, 3, dtype=np.uint8)
    model = SlotNet(SlotNetConfig.from_preset("tiny", prompt=prompt, image_size=64, patch_size=8))
    with torch.no_grad():  # make the random-weight logits O(1) (an exact rescale of the last layer)
        last = model.sam.mask_decoder.output_hypernetworks_mlps[0].proj_out
        last.weight.mul_(1e4)
        last.bias.mul_(1e4)
    model.save_pretrained(tmp_path / "ckpt")
    assert json.loads((tmp_path / "ckpt" / "config.json").read_text())["prompt"] == prompt
    loaded = SlotNet.from_pretrained(tmp_path / "ckpt")
    assert loaded.prompt == prompt
    first, again = model.predict(start, end), loaded.predict(start, end)
    assert first.logits.shape == (40, 56) and np.array_equal(first.logits, again.logits)
    # The mode is really used: the same weights with the paper's prompt give other logits.
    paper = SlotNet(SlotNetConfig.from_preset("tiny", prompt="diff", image_size=64, patch_size=8))
    paper.load_state_dict(model.state_dict())
    assert float(np.abs(paper.predict(start, end).logits - first.logits).max()) > 1e-3


def test_global_attention_and_no_rel_pos_change_the_vision_config_and_train_configs_pass_them() -> None:
    from train.cli import load_train_config
    from train.setup import build_model

    plain = SlotNetConfig.from_preset("tiny", image_size=128).sam["vision_config"]
    fast = SlotNetConfig.from_preset("tiny", image_size=128, global_attention=True, rel_pos=False).sam["vision_config"]
    assert plain["global_attn_indexes"] == [1, 3] and plain.get("use_rel_pos", True) is True
    assert fast["global_attn_indexes"] == [0, 1, 2, 3] and fast["use_rel_pos"] is False
    model = build_model(load_train_config(None, ["model.image_size=64", "model.global_attention=true", "model.rel_pos=false"]))
    layers = model.sam.vision_encoder.layers
    assert all(layer.window_size == 0 for layer in layers) and not any(layer.attn.use_rel_pos for layer in layers)
    assert not any("rel_pos" in name for name, _ in model.named_parameters())
    with pytest.raises(UserError, match="model.rel_pos applies to a random init only"):
        build_model(load_train_config(None, ["model.init_from=/nonexistent", "model.rel_pos=false"]))
