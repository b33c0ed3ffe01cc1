"""Export a Slot-Net checkpoint to ONNX or to one self-contained safetensors file.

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

safetensors (``slotnet.safetensors``): the state dict with the Slot-Net config JSON in the file
metadata (key ``slotnet_config``); ``load_safetensors_export`` rebuilds the model from it alone.
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import torch
from torch import nn

from slotnet.errors import UserError
from slotnet.model import TIED_KEY, SlotNet

ONNX_NAME = "slotnet.onnx"
SAFETENSORS_NAME = "slotnet.safetensors"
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


def export_safetensors(model: SlotNet, out_dir: str | Path) -> Path:
    """Write ``out_dir/slotnet.safetensors`` with the config in its metadata."""
    from safetensors.torch import save_file

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / SAFETENSORS_NAME
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items() if k != TIED_KEY}
    # one metadata key: safetensors orders metadata by hash map, two keys make identical exports differ
    save_file(state, str(path), metadata={"slotnet_config": json.dumps(model.config.to_dict(), sort_keys=True)})
    return path


def load_safetensors_export(path: str | Path) -> SlotNet:
    """Rebuild a :class:`SlotNet` from a file written by :func:`export_safetensors`."""
    from safetensors import safe_open
    from safetensors.torch import load_file

    from slotnet.checkpoints import load_state_strict
    from slotnet.model import SlotNetConfig

    path = Path(path)
    try:
        with safe_open(str(path), framework="pt") as handle:
            metadata = handle.metadata() or {}
    except Exception as err:  # safetensors' own error types
        raise UserError(f"{path}: not a readable safetensors file ({err})") from None
    if "slotnet_config" not in metadata:
        raise UserError(f"{path}: metadata field slotnet_config is missing (not a Slot-Net export)")
    model = SlotNet(SlotNetConfig.from_dict(json.loads(metadata["slotnet_config"]), source=str(path)))
    load_state_strict(model, load_file(str(path)), str(path), allowed_missing=(TIED_KEY,))
    return model.eval()
