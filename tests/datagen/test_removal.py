"""removal ``sdxl`` and ``lama`` end to end on tiny random-weight models (no mocks)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from datagen import hf
from datagen.removal.lama import LamaRemoval
from datagen.removal.sdxl import SDXLRemoval, feather_alpha, patch_similarity, removal_prompts
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.errors import UserError
from slotnet.imageio import dilate_mask as dilate
from tests.helpers.configs import datagen_config

pytestmark = pytest.mark.usefixtures("torch_one_thread")
SCENE = {"top": "mug", "bottom": "coaster", "style": "photo", "objects": "a mug", "background": "a kitchen"}


def make_image(height: int = 56, width: int = 72) -> tuple[ObjectCentricImage, SlotAnnotation]:
    """A textured crop with a bright square 'object' of 16x20 px in one slot."""
    rng = np.random.default_rng(0)
    end = rng.integers(40, 120, (height, width, 3), dtype=np.uint8)
    object_mask = np.zeros((height, width), bool)
    object_mask[20:36, 26:46] = True
    end[object_mask] = (230, 40, 40)
    slot = SlotAnnotation(0, object_mask.copy(), object_mask, None, "mug")
    return ObjectCentricImage("src_0", "mug on coaster", end, np.ones((height, width), np.float32), [slot]), slot


class FillWithKnownMean(torch.nn.Module):
    """A stand-in big-lama with the same I/O: (1,3,H,W) [0,1] image + (1,1,H,W) {0,1} mask -> image.

    It fills the hole with the per-channel mean of the known pixels (a hand-computable answer).
    """

    def forward(self, image: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        known = 1.0 - mask
        mean = (image * known).sum(dim=(2, 3), keepdim=True) / known.sum(dim=(2, 3), keepdim=True).clamp(min=1.0)
        return image * known + mean * mask


@pytest.fixture(scope="module")
def lama_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("lama") / "big-lama.pt"
    torch.jit.script(FillWithKnownMean()).save(str(path))
    return path


def test_sdxl_removal_pastes_back_exactly_and_is_seeded(tiny_models: dict[str, Path]) -> None:
    cfg = datagen_config(f"removal.model={tiny_models['inpaint']}", "removal.steps=2", "removal.dilate_px=3",
                   "removal.feather_px=2", "removal.residual_threshold=1.5")
    backend = SDXLRemoval(cfg)
    image, slot = make_image(58, 70)  # not a multiple of 8: worked at 56x72, resized back
    result = backend.remove(image, slot, SCENE, seed=11)
    hole = dilate(slot.object_mask, 3)
    assert result.start_image.shape == image.end_image.shape and result.start_image.dtype == np.uint8
    np.testing.assert_array_equal(result.start_image[~hole], image.end_image[~hole])
    # the red object is gone from its pixels (random weights give anything but the same red square)
    assert np.mean(np.all(result.start_image[slot.object_mask] == (230, 40, 40), axis=1)) < 0.05
    assert result.info["backend"] == "sdxl" and result.info["model_path"] == str(Path(tiny_models["inpaint"]).resolve())
    assert result.info["fallback"] is None and result.info["prefill"] == "opencv"
    again = backend.remove(image, slot, SCENE, seed=11)
    np.testing.assert_array_equal(again.start_image, result.start_image)
    other = backend.remove(image, slot, SCENE, seed=12)
    assert not np.array_equal(other.start_image[slot.object_mask], result.start_image[slot.object_mask])
    # a batch of two units gives each unit the output it gets alone (one generator per unit)
    batch = backend.remove_batch([(image, slot, SCENE, 11), (image, slot, SCENE, 12)])
    assert np.abs(batch[0].start_image.astype(int) - result.start_image).max() <= 1
    assert np.abs(batch[1].start_image.astype(int) - other.start_image).max() <= 1


def test_sdxl_second_round_runs_when_object_is_still_there(tiny_models: dict[str, Path], lama_file: Path) -> None:
    # threshold below any similarity: the check always says "object still there" -> lama second round
    cfg = datagen_config(f"removal.model={tiny_models['inpaint']}", "removal.steps=2", "removal.dilate_px=2",
                   "removal.residual_threshold=-2.0", "removal.fallback=lama", "removal.prefill=none",
                   f"removal.lama_model={lama_file}", f"removal.vae={tiny_models['inpaint'] / 'vae'}")
    assert SDXLRemoval.available(cfg, {})[0]
    image, slot = make_image(56, 72)
    result = SDXLRemoval(cfg).remove(image, slot, SCENE, seed=3)
    hole = dilate(slot.object_mask, 2)
    known = image.end_image[~hole].astype(np.float64) / 255.0
    expected = np.round(known.mean(axis=0) * 255.0)
    assert result.info["fallback"] == "lama" and result.info["lama_model"] == str(lama_file.resolve())
    assert result.info["vae"] == str(tiny_models["inpaint"] / "vae")  # the optional separate VAE folder loaded
    assert np.abs(result.start_image[hole].astype(float) - expected).max() <= 1.0
    np.testing.assert_array_equal(result.start_image[~hole], image.end_image[~hole])


def test_lama_backend_pads_to_8_and_pastes_back(lama_file: Path) -> None:
    cfg = datagen_config(f"removal.lama_model={lama_file}", "removal.dilate_px=1")
    ok, reason = LamaRemoval.available(cfg, {})
    assert ok, reason
    image, slot = make_image(61, 70)
    result = LamaRemoval(cfg).remove(image, slot, SCENE, seed=0)
    hole = dilate(slot.object_mask, 1)
    np.testing.assert_array_equal(result.start_image[~hole], image.end_image[~hole])
    assert result.start_image.shape == (61, 70, 3)
    fill = result.start_image[hole]
    assert (fill == fill[0]).all()  # one mean colour
    assert result.info["backend"] == "lama"


def test_available_only_when_paths_resolve_locally(tmp_path: Path, tiny_models: dict[str, Path]) -> None:
    ok, reason = SDXLRemoval.available(datagen_config(), {})
    assert not ok and reason == "removal.model is not set"
    ok, reason = SDXLRemoval.available(datagen_config("removal.model=nobody/not-a-cached-model-xyz"), {})
    assert not ok and "not in the local Hugging Face cache" in reason
    ok, reason = SDXLRemoval.available(datagen_config(f"removal.model={tmp_path / 'missing'}"), {})
    assert not ok and "removal.model" in reason
    # lama as pre-fill needs its file too
    ok, reason = SDXLRemoval.available(datagen_config(f"removal.model={tiny_models['inpaint']}", "removal.prefill=lama"), {})
    assert not ok and reason.startswith("removal.lama_model")
    assert SDXLRemoval.available(datagen_config(f"removal.model={tiny_models['inpaint']}"), {})[0]
    with pytest.raises(UserError, match="removal.prefill"):
        SDXLRemoval(datagen_config(f"removal.model={tiny_models['inpaint']}", "removal.prefill=magic"))


def test_mask_helpers_hand_cases() -> None:
    obj = np.zeros((9, 9), bool)
    obj[4, 4] = True
    hole = dilate(obj, 2)
    assert hole.sum() == 17 and hole[4, 2] and hole[2, 4] and not hole[2, 3]  # cv2 5x5 ellipse: 3 full rows + 2 tips
    alpha = feather_alpha(obj, hole, 2)
    assert alpha[4, 4] == 1.0 and (alpha[~hole] == 0).all() and 0 < alpha[4, 2] < 1
    a = np.zeros((4, 4, 3), np.uint8)
    a[:, :2] = 200
    region = np.ones((4, 4), bool)
    assert patch_similarity(a, a, region) == pytest.approx(1.0)
    assert patch_similarity(a, 255 - a, region) == pytest.approx(-1.0)
    flat = np.full((4, 4, 3), 100, np.uint8)
    assert patch_similarity(flat, flat, region) == pytest.approx(1.0)
    text, negative = removal_prompts(SCENE, SlotAnnotation(0, region, region, None, "teacup"))
    assert text.startswith("an empty coaster") and "photo" in text and negative.startswith("teacup")


def test_hf_device_dtype_and_generator(monkeypatch: pytest.MonkeyPatch) -> None:
    assert hf.select_device("auto") == ("cuda:0" if torch.cuda.is_available() else "cpu")
    from slotnet import devices

    for native in (True, False):  # auto picks bf16 on CPU only where the CPU has it in hardware
        monkeypatch.setattr(devices, "_this_cpu_has_native_bf16", lambda native=native: native)
        assert hf.select_dtype("auto", "cpu") == (torch.bfloat16 if native else torch.float32)
        assert hf.select_dtype("bf16", "cpu") == torch.bfloat16  # emulated (one warning) where not native
    assert hf.select_dtype("fp32", "cpu") == torch.float32
    with pytest.raises(UserError, match="fp16 on CPU"):
        hf.select_dtype("fp16", "cpu")
    with pytest.raises(UserError):
        hf.select_dtype("int3", "cpu")
    monkeypatch.setenv("LOCAL_RANK", "3")
    assert hf.local_rank() == 3
    if not torch.cuda.is_available():
        with pytest.raises(UserError, match="CUDA"):
            hf.select_device("cuda")
    g1, g2 = hf.cpu_generator(5), hf.cpu_generator(5)
    assert torch.equal(torch.randn(4, generator=g1), torch.randn(4, generator=g2))
    assert hf.multiple_of(58) == 56 and hf.multiple_of(61) == 64 and hf.multiple_of(3) == 8


def test_large_crops_are_inpainted_downscaled(tiny_models: dict[str, Path]) -> None:
    cfg = datagen_config(f"removal.model={tiny_models['inpaint']}", "removal.steps=2", "removal.dilate_px=2", "removal.max_side=32")
    backend = SDXLRemoval(cfg)
    image, slot = make_image(58, 70)
    assert backend._prepare(image, slot)[2] == (24, 32)  # 58x70 * 32/70 -> 26.5x32 -> multiples of 8
    result = backend.remove(image, slot, SCENE, seed=1)
    hole = dilate(slot.object_mask, 2)
    assert result.start_image.shape == (58, 70, 3)
    np.testing.assert_array_equal(result.start_image[~hole], image.end_image[~hole])
