"""`slotnet export`: a checkpoint to ONNX (uint8 start/end -> mask logits) or one safetensors file."""
from __future__ import annotations

import argparse
from pathlib import Path

SINGLE_FILE_NAME = "slotnet.safetensors"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, metavar="CKPT", help="Slot-Net checkpoint folder or hub id (org/name[@revision])")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    parser.add_argument("--format", choices=["onnx", "safetensors"], default="onnx",
                        help=f"onnx: slotnet.onnx; safetensors: {SINGLE_FILE_NAME} with the config in its metadata")
    parser.add_argument("--check", action=argparse.BooleanOptionalAction, default=True,
                        help="onnx: compare onnxruntime with PyTorch on a random input (default on)")


def run(args: argparse.Namespace) -> int:
    from importlib.util import find_spec

    from slotnet.errors import UserError
    from slotnet.model import SlotNet

    model = SlotNet.from_pretrained(args.checkpoint)
    if args.format == "safetensors":
        print(f"wrote {model.save_single_file(Path(args.out) / SINGLE_FILE_NAME)}")
        return 0
    if find_spec("onnx") is None:
        raise UserError("--format onnx needs the onnx package: pip install 'slotnet-factory[export]'")
    from slotnet.export import check_onnx, export_onnx

    path = export_onnx(model, args.out)
    print(f"wrote {path} (inputs start/end uint8 (B,3,{model.image_size},{model.image_size}), valid_hw int64 (B,2); "
          f"output logits (B,1,{model.image_size},{model.image_size}))")
    if args.check:
        max_error = check_onnx(model, path)
        print(f"onnxruntime vs PyTorch: max |logit difference| {max_error:.2e}")
    return 0
