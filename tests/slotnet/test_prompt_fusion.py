"""The ``fusion`` prompt projection: exactly ``linear`` at init, then a function of the START embedding too;
checkpoints round-trip; training configs build it and refuse unknown projections with one line, exit 2."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from slotnet.errors import UserError
from slotnet.model import SlotNet, SlotNetConfig
from slotnet.prompt_fusion import FusionPromptProjection, LinearPromptProjection


def _model(projection: str) -> SlotNet:
    return SlotNet(SlotNetConfig.from_preset("tiny", prompt="signed", prompt_projection=projection, image_size=64,
                                             patch_size=8))


def _pair(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    start = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
    end = start.copy()
    end[10:30, 20:40] = rng.integers(0, 256, 3, dtype=np.uint8)
    return start, end


def _randomise_mix(model: SlotNet) -> None:
    """Give the zero-initialised last conv of the mix weights, as training would."""
    with torch.no_grad():
        last = model.prompt_projection.mix[-1]
        last.weight.copy_(torch.randn(last.weight.shape, generator=torch.Generator().manual_seed(5)) * 0.1)


def test_a_fresh_fusion_model_computes_exactly_what_the_linear_one_does() -> None:
    linear, fusion = _model("linear"), _model("fusion")
    assert isinstance(fusion.prompt_projection, FusionPromptProjection)
    shared = {k: v for k, v in linear.state_dict().items() if k.startswith("sam.")}
    assert all(torch.equal(v, fusion.state_dict()[k]) for k, v in shared.items())  # same seed-fixed SAM init
    inputs = linear.prepare_inputs(*(torch.from_numpy(a).permute(2, 0, 1)[None] for a in _pair(1)))
    with torch.no_grad():
        assert torch.equal(linear(*inputs), fusion(*inputs))
    assert torch.equal(fusion.prompt_projection.linear.weight, linear.prompt_projection.weight)


def test_the_fusion_prompt_depends_on_the_start_embedding_and_the_linear_one_does_not() -> None:
    prompt, image, other_image = torch.randn(1, 64, 8, 8), torch.randn(1, 64, 8, 8), torch.randn(1, 64, 8, 8)
    linear = LinearPromptProjection(64)
    assert torch.equal(linear(prompt, image), linear(prompt, other_image))
    fusion = FusionPromptProjection(64)
    with torch.no_grad():
        fusion.mix[-1].weight.normal_(0.0, 0.1)
        assert float((fusion(prompt, image) - fusion(prompt, other_image)).abs().max()) > 1e-3
        # a change at one token reaches its 3 x 3 neighbours' dense prompt (two 3x3 convs: 2 tokens away), not further
        moved = image.clone()
        moved[..., 4, 4] += 1.0
        changed = (fusion(prompt, moved) - fusion(prompt, image)).abs().amax(dim=1)[0] > 0
    rows, cols = torch.nonzero(changed, as_tuple=True)
    assert changed[4, 4] and int(rows.min()) == 2 and int(rows.max()) == 6 and int(cols.min()) == 2 and int(cols.max()) == 6


def test_fusion_trains_with_the_decoder_and_round_trips(tmp_path: Path) -> None:
    model = _model("fusion")
    assert all(p.requires_grad for p in model.prompt_projection.parameters())
    model.set_trainable(["vision_encoder"])
    assert not any(p.requires_grad for p in model.prompt_projection.parameters())
    _randomise_mix(model)
    model.save_pretrained(tmp_path / "ckpt")
    assert json.loads((tmp_path / "ckpt" / "config.json").read_text())["prompt_projection"] == "fusion"
    loaded = SlotNet.from_pretrained(tmp_path / "ckpt")
    start, end = _pair(2)
    assert np.array_equal(model.predict(start, end).logits, loaded.predict(start, end).logits)
    assert {k for k in loaded.state_dict() if k.startswith("prompt_projection.")} == {
        f"prompt_projection.{name}" for name in ("linear.weight", "linear.bias", "mix.0.weight", "mix.0.bias",
                                                 "mix.2.weight", "mix.2.bias")}
    as_linear = _model("linear")  # the fused checkpoint's own mix is used: without it the logits differ
    as_linear.load_state_dict({**{k: v for k, v in loaded.state_dict().items() if k.startswith("sam.")},
                               "prompt_projection.weight": loaded.prompt_projection.linear.weight,
                               "prompt_projection.bias": loaded.prompt_projection.linear.bias})
    with torch.no_grad():
        for m in (loaded, as_linear):  # O(1) logits, so that the difference is visible
            m.sam.mask_decoder.output_hypernetworks_mlps[0].proj_out.weight.mul_(1e4)
    assert float(np.abs(loaded.predict(start, end).logits - as_linear.predict(start, end).logits).max()) > 1e-3


def test_training_configs_build_the_fusion_projection_and_refuse_unknown_ones(capsys) -> None:
    from train.cli import load_train_config, main
    from train.settings import check_config
    from train.setup import build_model

    cfg = load_train_config(None, ["model.image_size=64", "model.prompt_projection=fusion"])
    assert isinstance(build_model(cfg).prompt_projection, FusionPromptProjection)
    assert isinstance(build_model(load_train_config(None, ["model.image_size=64"])).prompt_projection,
                      LinearPromptProjection)  # the default is unchanged
    with pytest.raises(UserError, match="model.prompt_projection 'mlp' is unknown .*fusion"):
        check_config(load_train_config(None, ["data.train=x", "model.prompt_projection=mlp"]))
    assert main(["slotnet", "data.train=/nonexistent", "model.prompt_projection=mlp"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "model.prompt_projection 'mlp' is unknown" in err


def test_a_slotnet_init_from_must_have_the_configured_projection(tmp_path: Path) -> None:
    from train.cli import load_train_config
    from train.setup import build_model

    _model("linear").save_pretrained(tmp_path / "linear")
    base = [f"model.init_from={tmp_path / 'linear'}", "model.prompt=signed"]
    assert isinstance(build_model(load_train_config(None, base)).prompt_projection, LinearPromptProjection)
    with pytest.raises(UserError, match="model.prompt_projection is 'fusion' but the checkpoint .* uses 'linear'"):
        build_model(load_train_config(None, [*base, "model.prompt_projection=fusion"]))
