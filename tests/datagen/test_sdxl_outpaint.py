"""outpaint ``sdxl``: ZoeDepth + [inpaint, depth] ControlNet SDXL + SDXL refine, on tiny models (no mocks)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from datagen.outpaint.sdxl import SDXLOutpaint, depth_to_control, neutral_canvas, outpaint_prompt, paste_object, refine_mask
from slotnet.config import load_config
from tests.helpers.paths import DATAGEN_DEFAULTS

pytestmark = pytest.mark.usefixtures("torch_one_thread")
DEFAULTS = DATAGEN_DEFAULTS
SCENE = {"top": "mug", "bottom": "coaster", "style": "photo", "objects": "a mug", "background": "a kitchen"}


def outpaint_overrides(models: dict[str, Path]) -> list[str]:
    return [f"outpaint.model={models['base']}", f"outpaint.controlnet_inpaint={models['cn_inpaint']}",
            f"outpaint.controlnet_depth={models['cn_depth']}", f"outpaint.depth_model={models['zoe']}",
            f"outpaint.refine_model={models['inpaint']}", "outpaint.steps=2"]


def placed_canvas(size: int = 128) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    canvas = np.zeros((size, size, 3), np.uint8)
    alpha = np.zeros((size, size), np.float32)
    canvas[40:90, 30:100] = rng.integers(0, 255, (50, 70, 3), dtype=np.uint8)
    alpha[40:90, 30:100] = 1.0
    alpha[39, 30:100] = 0.5  # a soft edge row
    canvas[39, 30:100] = 200
    return canvas, alpha


def test_sdxl_outpaint_end_to_end(tiny_models: dict[str, Path]) -> None:
    cfg = load_config(DEFAULTS, None, outpaint_overrides(tiny_models))
    ok, reason = SDXLOutpaint.available(cfg, {})
    assert ok, reason
    backend = SDXLOutpaint(cfg)
    canvas, alpha = placed_canvas()
    full, info = backend.outpaint(canvas, alpha, SCENE, seed=21)
    assert full.shape == (128, 128, 3) and full.dtype == np.uint8
    np.testing.assert_array_equal(full[alpha >= 1], canvas[alpha >= 1])  # the object is pasted back exactly
    assert full[alpha == 0].std() > 1.0  # the background was generated (not left black)
    assert info["backend"] == "sdxl" and info["model_paths"]["controlnet_depth"] == str(Path(tiny_models["cn_depth"]).resolve())
    assert info["steps"] == 2 and info["controlnet_conditioning_scale"] == [0.5, 0.8]
    again, _ = backend.outpaint(canvas, alpha, SCENE, seed=21)
    np.testing.assert_array_equal(again, full)
    batch = backend.outpaint_batch([(canvas, alpha, SCENE, 21), (canvas, alpha, SCENE, 22)])
    assert np.abs(batch[0][0].astype(int) - full).max() <= 1
    assert not np.array_equal(batch[1][0][alpha == 0], full[alpha == 0])
    # one process, one copy: the refine pipeline IS the removal pipeline of the same folder
    from datagen.removal.sdxl import SDXLRemoval

    removal = SDXLRemoval(load_config(DEFAULTS, None, [f"removal.model={tiny_models['inpaint']}"]))
    assert removal.pipe is backend.refine


def test_available_names_the_first_missing_key(tiny_models: dict[str, Path]) -> None:
    overrides = [o for o in outpaint_overrides(tiny_models) if not o.startswith("outpaint.depth_model")]
    ok, reason = SDXLOutpaint.available(load_config(DEFAULTS, None, overrides), {})
    assert not ok and reason == "outpaint.depth_model is not set"


def test_helpers_hand_cases() -> None:
    canvas = np.full((2, 2, 3), 100, np.uint8)
    alpha = np.array([[1.0, 0.5], [0.0, 0.0]], np.float32)
    white = neutral_canvas(canvas, alpha)
    assert white[0, 0].tolist() == [100] * 3 and white[0, 1].tolist() == [178] * 3 and white[1, 0].tolist() == [255] * 3
    pasted = paste_object(np.zeros((2, 2, 3), np.uint8), canvas, alpha)
    assert pasted[0, 0].tolist() == [100] * 3 and pasted[0, 1].tolist() == [50] * 3 and pasted[1, 1].tolist() == [0] * 3
    depth = np.linspace(1.0, 5.0, 100).reshape(10, 10)
    control = depth_to_control(depth)
    assert control.shape == (10, 10, 3) and control[0, 0, 0] == 255 and control[-1, -1, 0] == 0  # near = bright
    mask = refine_mask(np.pad(np.ones((4, 4), np.float32), 6), 0)
    assert mask[0, 0] == 1.0 and mask[8, 8] == 0.0
    text, text_2 = outpaint_prompt(SCENE)
    assert text == "a kitchen, photo" and text_2 == "photo, a mug"


def test_fp16_variant_only_folders_load(tmp_path: Path, tiny_models: dict[str, Path]) -> None:
    """Repos such as destitech/controlnet-inpaint-dreamer-sdxl ship only *.fp16.safetensors."""
    import torch
    from diffusers import ControlNetModel

    from datagen import hf

    source = ControlNetModel.from_pretrained(tiny_models["cn_inpaint"])
    source.save_pretrained(tmp_path / "cn", variant="fp16")
    assert sorted(p.name for p in (tmp_path / "cn").iterdir()) == ["config.json", "diffusion_pytorch_model.fp16.safetensors"]
    loaded = hf.from_pretrained(ControlNetModel, str(tmp_path / "cn"))
    first = next(iter(source.state_dict()))
    assert torch.equal(loaded.state_dict()[first], source.state_dict()[first])
    with pytest.raises(OSError):
        hf.from_pretrained(ControlNetModel, str(tmp_path))  # neither plain nor fp16 weights: the first error
    cfg = load_config(DEFAULTS, None, [*outpaint_overrides(tiny_models), f"outpaint.vae={tmp_path / 'no_vae'}"])
    ok, reason = SDXLOutpaint.available(cfg, {})
    assert not ok and reason.startswith("outpaint.vae")
