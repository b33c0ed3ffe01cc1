"""Export a Slot-Net to ONNX (the single-file safetensors export is ``SlotNet.save_single_file``).

ONNX graph (``slotnet.onnx``), opset 17, dynamic batch:

* inputs ``start`` uint8 (B,3,S,S), ``end`` uint8 (B,3,S,S): RGB images already resized so the
  longest side is S (bilinear, antialiased, rounded to uint8) and zero-padded bottom/right;
  ``valid_hw`` int64 (B,2): the (h, w) of the unpadded region.
* output ``logits`` float32 (B,1,S,S): mask logits at S x S (mask = logits > 0); crop
  ``[:h, :w]`` and resize to the original size on the host.

The graph takes raw uint8 (not normalised pixels) so robot code does not have to reproduce the
grayscale difference and SAM's normalisation; it holds exactly
:meth:`SlotNet.prepare_letterboxed` + forward + upscale, so with the host-side
``slotnet.preprocessing.letterbox_uint8`` it gives the numbers of ``SlotNet.predict``.
``valid_hw`` is needed because SAM pads with zeros *after* normalisation (not a uint8 colour).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from slotnet.errors import UserError
from slotnet.model import SlotNet

ONNX_NAME = "slotnet.onnx"
ONNX_OPSET = 17


class OnnxSlotNet(nn.Module):
    """(start u8 (B,3,S,S), end u8 (B,3,S,S), valid_hw i64 (B,2)) -> logits f32 (B,1,S,S)."""

    def __init__(self, model: SlotNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, start: torch.Tensor, end: torch.Tensor, valid_hw: torch.Tensor) -> torch.Tensor:
        pixel_start, pixel_prompt = self.model.prepare_letterboxed(start, end, valid_hw)
        return self.model.upscale_logits(self.model(pixel_start, pixel_prompt))


def example_inputs(model: SlotNet, batch: int = 1, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Random letterboxed uint8 inputs (B,3,S,S) x2 and a full valid_hw (B,2) for tracing/tests."""
    generator = torch.Generator().manual_seed(seed)
    size = model.image_size
    start = torch.randint(0, 256, (batch, 3, size, size), dtype=torch.uint8, generator=generator)
    end = start.clone()
    end[:, :, size // 4: size // 2, size // 4: size // 2] = 0
    valid_hw = torch.tensor([[size, size]] * batch, dtype=torch.int64)
    return start, end, valid_hw


def export_onnx(model: SlotNet, out_dir: str | Path) -> Path:
    """Write ``out_dir/slotnet.onnx`` (fp32, dynamic batch) and return its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / ONNX_NAME
    wrapper = OnnxSlotNet(model.float().eval()).eval()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TracerWarnings: shapes are constant except the batch axis
        torch.onnx.export(
            wrapper, example_inputs(model, batch=2), str(path), dynamo=False, opset_version=ONNX_OPSET,
            input_names=["start", "end", "valid_hw"], output_names=["logits"],
            dynamic_axes={"start": {0: "batch"}, "end": {0: "batch"}, "valid_hw": {0: "batch"},
                          "logits": {0: "batch"}},
        )
    return path


def check_onnx(model: SlotNet, path: str | Path) -> float:
    """Max absolute logit difference between onnxruntime and PyTorch on a random batch of 2."""
    try:
        import onnxruntime
    except ImportError:
        raise UserError("--check needs onnxruntime: pip install 'slotnet-factory[export]' (or --no-check)") from None
    inputs = example_inputs(model, batch=2, seed=1)
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    onnx_logits = session.run(None, {"start": inputs[0].numpy(), "end": inputs[1].numpy(), "valid_hw": inputs[2].numpy()})[0]
    with torch.inference_mode():
        torch_logits = OnnxSlotNet(model).eval()(*inputs).numpy()
    return float(np.abs(onnx_logits - torch_logits).max())
