"""`slotnet init`: write a Slot-Net checkpoint from SAM weights (or a random preset)."""
from __future__ import annotations

import argparse
from pathlib import Path

from slotnet.preprocessing import PROMPT_MODES
from slotnet.prompt_fusion import PROMPT_PROJECTIONS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--from-sam", metavar="SRC",
                        help="SAM weights: a transformers SAM folder, its hub id (facebook/sam-vit-base[@rev]) or an original .pth")
    source.add_argument("--preset", choices=["tiny", "vit_b", "vit_l", "vit_h"],
                        help="random weights of a preset (seed-fixed, for tests and CPU training)")
    parser.add_argument("--out", required=True, metavar="CKPT", help="checkpoint folder to write")
    parser.add_argument("--prompt", choices=list(PROMPT_MODES), default="diff",
                        help="prompt image: gray |start-end| (paper) or the end image (ablation)")
    parser.add_argument("--prompt-projection", choices=list(PROMPT_PROJECTIONS), default="linear",
                        help="identity-initialised 1x1 conv on the prompt embedding, none, or fusion "
                             "(the conv plus a zero-initialised mix of the start and prompt embeddings)")
    parser.add_argument("--image-size", type=int, default=None, help="with --preset: override the input side")


def run(args: argparse.Namespace) -> int:
    from slotnet.checkpoints import slotnet_from_sam
    from slotnet.errors import UserError
    from slotnet.model import SlotNet, SlotNetConfig, count_parameters
    from slotnet.model_card import CardFacts

    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        raise UserError(f"--out {out} exists and is not empty")
    if args.from_sam:
        if args.image_size is not None:
            raise UserError("--image-size only goes with --preset (SAM weights fix the size)")
        model = slotnet_from_sam(args.from_sam, prompt=args.prompt, prompt_projection=args.prompt_projection)
        model.card = CardFacts(base_model=str(args.from_sam))
    else:
        model = SlotNet(SlotNetConfig.from_preset(args.preset, prompt=args.prompt,
                                                  prompt_projection=args.prompt_projection, image_size=args.image_size))
    model.save_pretrained(out)
    print(f"wrote {out} (preset {model.config.preset}, prompt {model.config.prompt}, "
          f"image size {model.image_size}, {count_parameters(model) / 1e6:.2f} M parameters)")
    return 0
