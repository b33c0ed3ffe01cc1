"""`slotnet export`: ONNX (checked with onnxruntime) and single-file safetensors (tiny 64 px)."""
from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import onnxruntime
import pytest
import torch

from slotnet import preprocessing as prep
from slotnet.cli import main
from slotnet.model import SlotNet, SlotNetConfig
from slotnet.state_dicts import read_safetensors_metadata


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    model = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8)).eval()
    with torch.no_grad():  # O(1) logits from random weights (exact rescale of the used hypernetwork output)
        last = model.sam.mask_decoder.output_hypernetworks_mlps[0].proj_out
        last.weight.mul_(3e3)
        last.bias.mul_(3e3)
    model.save_pretrained(root / "ckpt")
    return root


@pytest.fixture(scope="module")
def onnx_export(checkpoint) -> tuple[Path, str]:
    """``slotnet export --format onnx`` of the checkpoint, once per module: (slotnet.onnx, stdout)."""
    out = checkpoint / "onnx"
    with contextlib.redirect_stdout(io.StringIO()) as stdout:
        code = main(["export", "--checkpoint", str(checkpoint / "ckpt"), "--out", str(out), "--format", "onnx"])
    assert code == 0
    return out / "slotnet.onnx", stdout.getvalue()


def test_onnx_matches_pytorch(checkpoint, onnx_export) -> None:
    onnx_path, out = onnx_export
    assert float(out.split("max |logit difference| ")[1].split()[0]) < 1e-4  # the CLI's own --check
    model = SlotNet.from_pretrained(checkpoint / "ckpt")
    session = onnxruntime.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["start", "end", "valid_hw"]
    rng = np.random.default_rng(3)
    for batch in (1, 3):  # dynamic batch axis
        start = rng.integers(0, 256, (batch, 3, 64, 64), dtype=np.uint8)
        end = start.copy()
        end[:, :, 8:30, 10:40] = 255
        valid_hw = np.array([[64, 64]] + [[46, 64]] * (batch - 1), dtype=np.int64)
        onnx_logits = session.run(None, {"start": start, "end": end, "valid_hw": valid_hw})[0]
        with torch.inference_mode():
            pixels = model.prepare_letterboxed(torch.from_numpy(start), torch.from_numpy(end), torch.from_numpy(valid_hw))
            torch_logits = model.upscale_logits(model(*pixels)).numpy()
        assert onnx_logits.shape == (batch, 1, 64, 64)
        assert np.abs(torch_logits).max() > 1.0  # the comparison below is not between near-zero numbers
        np.testing.assert_allclose(onnx_logits, torch_logits, atol=1e-4, rtol=0)


def test_onnx_with_host_letterbox_equals_predict(checkpoint, onnx_export) -> None:
    onnx_path, _ = onnx_export
    model = SlotNet.from_pretrained(checkpoint / "ckpt")
    rng = np.random.default_rng(4)
    start = rng.integers(0, 256, (50, 70, 3), dtype=np.uint8)
    end = start.copy()
    end[5:25, 30:60] = (10, 200, 10)
    start_sq, valid = prep.letterbox_uint8(prep.images_to_tensor([start]), 64)
    end_sq, _ = prep.letterbox_uint8(prep.images_to_tensor([end]), 64)
    session = onnxruntime.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    logits = session.run(None, {"start": start_sq.numpy(), "end": end_sq.numpy(),
                                "valid_hw": np.array([valid], dtype=np.int64)})[0]
    original = prep.logits_to_original(torch.from_numpy(logits), valid, (50, 70), 64)[0, 0].numpy()
    prediction = model.predict(start, end)
    np.testing.assert_allclose(original, prediction.logits, atol=1e-4, rtol=0)
    assert 0 < prediction.mask.mean() < 1


def test_safetensors_export_rebuilds_the_model(checkpoint, capsys) -> None:
    code = main(["export", "--checkpoint", str(checkpoint / "ckpt"), "--out", str(checkpoint / "st"),
                 "--format", "safetensors"])
    assert code == 0
    path = checkpoint / "st" / "slotnet.safetensors"
    assert json.loads(read_safetensors_metadata(path)["slotnet_config"])["prompt"] == "diff"
    exported = SlotNet.from_pretrained(path)
    original = SlotNet.from_pretrained(checkpoint / "ckpt")
    for key, value in original.state_dict().items():
        assert torch.equal(exported.state_dict()[key], value), key


def test_export_of_a_non_slotnet_folder_exits_2(tmp_path, capsys) -> None:
    code = main(["export", "--checkpoint", str(tmp_path), "--out", str(tmp_path / "o")])
    assert code == 2 and "not a Slot-Net checkpoint" in capsys.readouterr().err
