"""Starting from SAM in both layouts, `slotnet init` and `slotnet predict` (tiny 64 px SAM)."""
from __future__ import annotations

import json
import re
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from slotnet import sam_convert
from slotnet.checkpoints import slotnet_from_sam
from slotnet.cli import main
from slotnet.devices import cpu_has_native_bf16
from slotnet.errors import UserError
from slotnet.imageio import read_image, write_image
from slotnet.model import SlotNet, SlotNetConfig
from tests.helpers.paths import TEST_DATA


@pytest.fixture(scope="module")
def sam_sources(tmp_path_factory) -> dict[str, Any]:
    """One tiny random SAM written as a transformers folder and as an original segment-anything .pth."""
    root = tmp_path_factory.mktemp("sam")
    torch.manual_seed(7)
    from transformers import SamModel

    sam = SamModel(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8).sam_config()).eval()
    with torch.no_grad():  # make random-weight logits O(1) so masks are non-trivial (exact rescale)
        last = sam.mask_decoder.output_hypernetworks_mlps[0].proj_out
        last.weight.mul_(3e3)
        last.bias.mul_(3e3)
    sam.save_pretrained(root / "hf_sam")
    torch.save(sam_convert.hf_to_original(sam.state_dict()), root / "sam_tiny.pth")
    rng = np.random.default_rng(0)
    start = rng.integers(0, 256, (48, 80, 3), dtype=np.uint8)
    end = start.copy()
    end[10:30, 20:50] = (200, 30, 30)
    write_image(root / "start.png", start)
    write_image(root / "end.png", end)
    return {"root": root, "hf": root / "hf_sam", "pth": root / "sam_tiny.pth", "start": root / "start.png",
            "end": root / "end.png", "state": sam.state_dict()}


RELEASE_KEYS = TEST_DATA / "sam_original_keys.json"


def release_keys(preset: str) -> dict[str, list[int]]:
    """Key -> shape of the original release file of ``preset`` (``sam_vit_b_01ec64.pth`` ...), committed as data."""
    return json.loads(RELEASE_KEYS.read_text())[preset]


def _numbered(key: str) -> str:
    return re.sub(r"\.(blocks|layers)\.\d+\.", r".\1.N.", key)


def test_original_key_names_follow_segment_anything(sam_sources) -> None:
    hf_state = sam_sources["state"]
    original = torch.load(sam_sources["pth"], weights_only=True)
    # The same names as the real sam_vit_b_01ec64.pth, up to the number of blocks/layers
    assert {_numbered(k) for k in original} == {_numbered(k) for k in release_keys("vit_b")}
    # every HF key but the duplicated tied one
    assert len(original) == len(hf_state) - 1
    assert set(sam_convert.original_to_hf(original)) == set(hf_state)


def test_rename_rules_on_hand_picked_keys() -> None:
    probe = torch.zeros(1)
    renamed = sam_convert.original_to_hf({
        "image_encoder.blocks.0.norm1.weight": probe,
        "mask_decoder.output_hypernetworks_mlps.2.layers.1.bias": probe,
        "mask_decoder.iou_prediction_head.layers.2.weight": probe,
        "prompt_encoder.mask_downscaling.4.bias": probe,
        "prompt_encoder.pe_layer.positional_encoding_gaussian_matrix": probe,
        "mask_decoder.transformer.norm_final_attn.weight": probe,
        "pixel_mean": probe,
    })
    assert set(renamed) == {
        "vision_encoder.layers.0.layer_norm1.weight", "mask_decoder.output_hypernetworks_mlps.2.layers.0.bias",
        "mask_decoder.iou_prediction_head.proj_out.weight", "prompt_encoder.mask_embed.layer_norm2.bias",
        "prompt_encoder.shared_embedding.positional_embedding", "shared_image_embedding.positional_embedding",
        "mask_decoder.transformer.layer_norm_final_attn.weight"}


def test_architecture_is_inferred_from_shapes(sam_sources) -> None:
    config, preset = sam_convert.infer_sam_config(sam_convert.original_to_hf(torch.load(sam_sources["pth"])), "x")
    vision = config.vision_config
    assert (vision.hidden_size, vision.num_hidden_layers, vision.num_attention_heads, vision.image_size,
            vision.patch_size, vision.window_size, list(vision.global_attn_indexes), vision.mlp_dim) == (
        128, 4, 4, 64, 8, 4, [1, 3], 512)
    assert (config.mask_decoder_config.hidden_size, config.mask_decoder_config.mlp_dim,
            config.mask_decoder_config.iou_head_hidden_dim) == (64, 256, 64)
    assert preset == "custom"


def test_both_layouts_load_identical_weights_and_outputs(sam_sources) -> None:
    from_hf = slotnet_from_sam(sam_sources["hf"])
    from_pth = slotnet_from_sam(sam_sources["pth"])
    assert from_hf.config.to_dict() == from_pth.config.to_dict()
    hf_state, pth_state = from_hf.state_dict(), from_pth.state_dict()
    assert hf_state.keys() == pth_state.keys()
    for key in hf_state:
        assert torch.equal(hf_state[key], pth_state[key]), key
    sam_state = from_hf.sam.state_dict()  # both tied names
    assert sam_state.keys() == sam_sources["state"].keys()
    for key, value in sam_sources["state"].items():  # and they are SAM's own weights
        assert torch.equal(sam_state[key], value), key
    start, end = read_image(sam_sources["start"]), read_image(sam_sources["end"])
    a, b = from_hf.predict(start, end), from_pth.predict(start, end)
    assert np.array_equal(a.logits, b.logits) and 0 < a.mask.mean() < 1


def test_old_hub_config_fields_are_dropped(sam_sources, tmp_path) -> None:
    import shutil

    shutil.copytree(sam_sources["hf"], tmp_path / "old_sam")
    config = json.loads((tmp_path / "old_sam" / "config.json").read_text())
    config["vision_config"].update({"dropout": 0.0, "projection_dim": 512, "do_sample": False, "bad_words_ids": None})
    (tmp_path / "old_sam" / "config.json").write_text(json.dumps(config))
    model = slotnet_from_sam(tmp_path / "old_sam")
    assert not {"dropout", "projection_dim", "do_sample"} & set(model.config.sam["vision_config"])
    assert model.config.to_dict() == slotnet_from_sam(sam_sources["hf"]).config.to_dict()


def test_wrapped_checkpoint_is_unwrapped_with_a_warning(sam_sources, tmp_path) -> None:
    original = torch.load(sam_sources["pth"], weights_only=True)
    torch.save({"model": {f"module.{k}": v for k, v in original.items()}, "epoch": 3}, tmp_path / "medsam.pth")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = slotnet_from_sam(tmp_path / "medsam.pth")
    messages = [str(w.message) for w in caught]
    assert any("unwrapped the state dict stored under key 'model'" in m for m in messages), messages
    assert any("stripped the 'module.' prefix" in m for m in messages), messages
    reference = slotnet_from_sam(sam_sources["pth"]).state_dict()
    assert all(torch.equal(v, reference[k]) for k, v in model.state_dict().items())


def test_missing_and_unexpected_keys_are_named(sam_sources, tmp_path) -> None:
    original = torch.load(sam_sources["pth"], weights_only=True)
    broken = dict(original)
    del broken["mask_decoder.iou_token.weight"]
    broken["mask_decoder.extra_head.weight"] = torch.zeros(2)
    del broken["mask_decoder.transformer.layers.0.norm2.bias"]
    torch.save(broken, tmp_path / "broken.pth")
    with pytest.raises(UserError, match="key mask_decoder.iou_token.weight is missing"):
        slotnet_from_sam(tmp_path / "broken.pth")
    broken["mask_decoder.iou_token.weight"] = original["mask_decoder.iou_token.weight"]
    torch.save(broken, tmp_path / "broken.pth")
    with pytest.raises(UserError) as err:
        slotnet_from_sam(tmp_path / "broken.pth")
    message = str(err.value)
    assert "missing keys sam.mask_decoder.transformer.layers.0.layer_norm2.bias" in message
    assert "unexpected keys sam.mask_decoder.extra_head.weight" in message
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="junk.pth: cannot be read with torch.load"):
        slotnet_from_sam(tmp_path / "junk.pth")


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_init_from_both_layouts_gives_identical_state_dicts_and_masks(sam_sources, tmp_path, capsys) -> None:
    for name, src in (("c1", sam_sources["hf"]), ("c2", sam_sources["pth"])):
        code, out, _ = _run(["init", "--from-sam", src, "--out", tmp_path / name], capsys)
        assert code == 0 and "image size 64" in out
    first, second = (load_file(str(tmp_path / n / "model.safetensors")) for n in ("c1", "c2"))
    assert (tmp_path / "c1" / "model.safetensors").read_bytes() == (tmp_path / "c2" / "model.safetensors").read_bytes()
    assert first.keys() == second.keys() and all(torch.equal(first[k], second[k]) for k in first)
    assert json.loads((tmp_path / "c1" / "config.json").read_text()) == json.loads(
        (tmp_path / "c2" / "config.json").read_text())
    for name in ("c1", "c2"):
        code, out, _ = _run(["predict", "--checkpoint", tmp_path / name, "--start", sam_sources["start"],
                             "--end", sam_sources["end"], "--out", tmp_path / f"{name}.png",
                             "--overlay", tmp_path / f"{name}_overlay.jpg", "--refine", "none"], capsys)
        assert code == 0 and out.startswith("score 0.")
    mask_bytes = (tmp_path / "c1.png").read_bytes()
    assert mask_bytes == (tmp_path / "c2.png").read_bytes()
    mask = cv2.imread(str(tmp_path / "c1.png"), cv2.IMREAD_UNCHANGED)
    assert mask.shape == (48, 80) and set(np.unique(mask).tolist()) == {0, 255}
    assert read_image(tmp_path / "c1_overlay.jpg").shape == (48, 80, 3)


def test_init_from_preset_and_end_prompt(tmp_path, capsys) -> None:
    code, _, _ = _run(["init", "--preset", "tiny", "--image-size", "64", "--prompt", "end", "--out", tmp_path / "c"],
                      capsys)
    assert code == 0
    model = SlotNet.from_pretrained(tmp_path / "c")
    assert (model.image_size, model.config.prompt) == (64, "end")
    code, _, err = _run(["init", "--preset", "tiny", "--out", tmp_path / "c"], capsys)
    assert code == 2 and "exists and is not empty" in err


def _write_clip(path: Path, frames: list[np.ndarray]) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 5.0, (frames[0].shape[1], frames[0].shape[0]))
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()


def test_predict_from_video_frames(sam_sources, tmp_path, capsys) -> None:

    checkpoint = tmp_path / "ckpt"
    slotnet_from_sam(sam_sources["pth"]).save_pretrained(checkpoint)
    start, end = read_image(sam_sources["start"]), read_image(sam_sources["end"])
    _write_clip(tmp_path / "clip.mp4", [start, start, end, end])
    code, out, _ = _run(["predict", "--checkpoint", checkpoint, "--video", tmp_path / "clip.mp4", "--start-frame", "0",
                         "--end-frame", "-1", "--dtype", "bf16" if cpu_has_native_bf16() else "fp32", "--out", tmp_path / "m.png"],
                        capsys)
    assert code == 0, out
    assert cv2.imread(str(tmp_path / "m.png"), cv2.IMREAD_UNCHANGED).shape == (48, 80)
    code, _, err = _run(["predict", "--checkpoint", checkpoint, "--video", tmp_path / "clip.mp4",
                         "--end-frame", "9", "--out", tmp_path / "m.png"], capsys)
    assert code == 2 and "--end-frame 9 is out of range (the video has 4 frames)" in err


def test_predict_bad_inputs_exit_2_with_one_line(sam_sources, tmp_path, capsys) -> None:
    checkpoint = tmp_path / "ckpt"
    slotnet_from_sam(sam_sources["pth"]).save_pretrained(checkpoint)
    (tmp_path / "broken.png").write_bytes(b"\x89PNG garbage")
    write_image(tmp_path / "small.png", np.zeros((20, 30, 3), np.uint8))
    cases = [
        (["--start", tmp_path / "broken.png", "--end", sam_sources["end"]], "broken.png: not a decodable image"),
        (["--start", sam_sources["start"], "--end", tmp_path / "small.png"], "end image is 30x20 but start image"),
        (["--start", sam_sources["start"], "--end", sam_sources["end"], "--checkpoint", sam_sources["hf"]],
         "model_type is 'sam', not 'slotnet'"),
        (["--start", sam_sources["start"], "--end", sam_sources["end"], "--checkpoint", tmp_path],
         "no config.json (not a Slot-Net checkpoint)"),
        (["--start", sam_sources["start"], "--end", sam_sources["end"], "--dtype", "fp32", "--device", "tpu"],
         "--device 'tpu' is unknown"),
    ]
    for extra, expected in cases:
        argv = ["predict", "--out", tmp_path / "m.png"] + extra
        if "--checkpoint" not in extra:
            argv += ["--checkpoint", checkpoint]
        code, _, err = _run(argv, capsys)
        assert code == 2, expected
        assert expected in err and err.count("\n") == 1, err


def test_overlay_tints_only_the_mask() -> None:
    from slotnet.sheet import overlay_mask

    image = np.full((40, 40, 3), 100, np.uint8)
    mask = np.zeros((40, 40), bool)
    mask[10:30, 10:30] = True
    out = overlay_mask(image, mask, color=(0, 255, 0), alpha=0.5)
    assert out[20, 20].tolist() == [50, 178, 50]  # 100 * 0.5 + (0, 255, 0) * 0.5, rounded half to even
    assert out[10, 20].tolist() == [0, 255, 0]  # the outline
    assert out[2, 2].tolist() == [100, 100, 100] and np.array_equal(out[~mask], image[~mask])
    assert np.array_equal(overlay_mask(image, np.zeros((40, 40), bool)), image)


def _release_state(preset: str) -> dict[str, torch.Tensor]:
    """A state dict with the release's names and shapes; tensor i holds the value i (a stride-0 view: no memory)."""
    return {key: torch.tensor(float(i)).expand(shape) for i, (key, shape) in enumerate(release_keys(preset).items())}


@pytest.mark.parametrize("preset", ["vit_b", "vit_l", "vit_h"])
def test_real_sam_release_keys_convert_to_a_strict_hf_sam(preset: str) -> None:
    """The committed names/shapes of Meta's release files -> HF SamModel keys, loaded strictly, architecture inferred."""
    from transformers import SamModel

    original = _release_state(preset)
    hf_state = sam_convert.original_to_hf(original)
    config, name = sam_convert.infer_sam_config(hf_state, preset)
    assert name == preset
    expected = SlotNetConfig.from_preset(preset).sam_config()
    for sub in ("vision_config", "prompt_encoder_config", "mask_decoder_config"):
        got, want = getattr(config, sub).to_dict(), getattr(expected, sub).to_dict()
        for key in ("hidden_size", "num_hidden_layers", "num_attention_heads", "mlp_dim", "image_size", "patch_size",
                    "window_size", "global_attn_indexes", "output_channels", "num_pos_feats", "iou_head_hidden_dim",
                    "mask_input_channels", "attention_downsample_rate", "num_multimask_outputs"):
            if key in want:
                assert list(np.atleast_1d(got[key])) == list(np.atleast_1d(want[key])), (sub, key)
    with torch.device("meta"):  # shapes only: no memory, no init time
        sam = SamModel(config)
    sam.load_state_dict(hf_state, strict=True, assign=True)  # raises on a missing, unexpected or mis-shaped key
    loaded = sam.state_dict()
    assert float(loaded["vision_encoder.layers.3.attn.qkv.weight"][0, 0]) == list(original).index(
        "image_encoder.blocks.3.attn.qkv.weight")
    gaussian = float(original["prompt_encoder.pe_layer.positional_encoding_gaussian_matrix"][0, 0])
    assert float(loaded["shared_image_embedding.positional_embedding"][0, 0]) == gaussian
    # and back: the inverse the tests use to write .pth files gives exactly the release layout
    with torch.device("meta"):
        reference = SamModel(expected).state_dict()
    assert {k: list(v.shape) for k, v in sam_convert.hf_to_original(reference).items()} == release_keys(preset)


def test_release_keys_fit_a_slotnet_strictly() -> None:
    """Slot-Net's state dict is the release's SAM (prefixed, tied duplicate once) plus the prompt projection."""
    from slotnet.state_dicts import SAM_TIED_KEY

    hf_state = sam_convert.original_to_hf(_release_state("vit_b"))
    config, preset = sam_convert.infer_sam_config(hf_state, "vit_b")
    with torch.device("meta"):
        model = SlotNet(SlotNetConfig.from_sam_config(config, preset=preset))
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items() if not k.startswith("prompt_projection.")}
    assert expected == {f"sam.{k}": tuple(v.shape) for k, v in hf_state.items() if k != SAM_TIED_KEY}
