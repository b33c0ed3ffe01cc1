"""`slotnet export`: a checkpoint to ONNX (uint8 start/end -> mask logits) or one safetensors file."""
from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, metavar="CKPT", help="Slot-Net checkpoint folder")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    parser.add_argument("--format", choices=["onnx", "safetensors"], default="onnx",
                        help="onnx: slotnet.onnx; safetensors: slotnet.safetensors with the config in its metadata")
    parser.add_argument("--check", action=argparse.BooleanOptionalAction, default=True,
                        help="onnx: compare onnxruntime with PyTorch on a random input (default on)")


def run(args: argparse.Namespace) -> int:
    from slotnet.errors import UserError
    from slotnet.model import SlotNet

    model = SlotNet.from_pretrained(args.checkpoint)
    if args.format == "safetensors":
        from slotnet.export import export_safetensors

        print(f"wrote {export_safetensors(model, args.out)}")
        return 0
    try:
        import onnx  # noqa: F401
    except ImportError:
        raise UserError("--format onnx needs the onnx package: pip install 'slotnet-factory[export]'") from None
    from slotnet.export import export_onnx

    path = export_onnx(model, args.out)
    print(f"wrote {path} (inputs start/end uint8 (B,3,{model.image_size},{model.image_size}), valid_hw int64 (B,2); "
          f"output logits (B,1,{model.image_size},{model.image_size}))")
    if args.check:
        max_error = check_onnx(model, path)
        print(f"onnxruntime vs PyTorch: max |logit difference| {max_error:.2e}")
    return 0


def check_onnx(model: "object", path: "object") -> float:
    """Max absolute logit difference between onnxruntime and PyTorch on a random batch of 2."""
    import numpy as np
    import torch

    from slotnet.errors import UserError
    from slotnet.export import OnnxSlotNet, example_inputs

    try:
        import onnxruntime
    except ImportError:
        raise UserError("--check needs onnxruntime: pip install 'slotnet-factory[export]' (or --no-check)") from None
    inputs = example_inputs(model, batch=2, seed=1)  # type: ignore[arg-type]
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    onnx_logits = session.run(None, {"start": inputs[0].numpy(), "end": inputs[1].numpy(), "valid_hw": inputs[2].numpy()})[0]
    with torch.inference_mode():
        torch_logits = OnnxSlotNet(model).eval()(*inputs).numpy()  # type: ignore[arg-type]
    return float(np.abs(onnx_logits - torch_logits).max())
