"""`slotnet predict`: the slot mask of a start/end pair or of two frames of a video."""
from __future__ import annotations

import argparse
from pathlib import Path

from slotnet.arrival import SELECTS
from slotnet.refine import add_refine_argument, refine_option


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, metavar="CKPT", help="Slot-Net checkpoint folder or hub id (org/name[@revision])")
    parser.add_argument("--start", metavar="IMAGE", help="start frame: the slot still empty")
    parser.add_argument("--end", metavar="IMAGE", help="end frame: the object placed in the slot")
    parser.add_argument("--video", metavar="CLIP", help="a pick-place video instead of --start/--end")
    parser.add_argument("--start-frame", type=int, default=0, help="with --video: start frame index (default 0)")
    parser.add_argument("--end-frame", type=int, default=-1, help="with --video: end frame index, negative from the end")
    parser.add_argument("--out", required=True, metavar="MASK.png", help="binary 0/255 mask PNG at the input size")
    parser.add_argument("--overlay", metavar="PICTURE", help="also write the start image with the mask tinted")
    parser.add_argument("--crop", default="auto", metavar="auto|none|change|arrival|X0,Y0,X1,Y1",
                        help="predict on a crop and paste the mask back: change = around where start and end differ, "
                             "arrival = around the changed region the object arrived in (not its start place) "
                             "(grown and squared, settings in slotnet/defaults.yaml's framing), or a pixel box; "
                             "auto (default) = the crop the checkpoint was trained on (config.json's framing; none when unset)")
    parser.add_argument("--select", default="all", choices=SELECTS,
                        help="arrival: where the slot covers both changed regions (the object's start place and its "
                             "slot), take it off the start place, told by which frame shows the object where "
                             "(slotnet/arrival.py; default all: the model's mask as it is)")
    add_refine_argument(parser)
    parser.add_argument("--device", default="cpu", help="auto, cpu, cuda or cuda:N (default cpu)")
    parser.add_argument("--dtype", default="fp32",
                        help="fp32, bf16 (autocast; emulated and slow on a CPU without native bf16) or auto (default fp32)")


def run(args: argparse.Namespace) -> int:
    from slotnet.arrival import ArrivalSelect
    from slotnet.devices import autocast_dtype, resolve_device, resolve_dtype
    from slotnet.errors import UserError
    from slotnet.framing import FramedSlotNet, parse_crop
    from slotnet.imageio import write_image
    from slotnet.inference import read_pair
    from slotnet.sheet import overlay_mask
    from slotnet.video import read_video_pair

    if args.video and (args.start or args.end):
        raise UserError("give either --video or --start/--end, not both")
    if not args.video and not (args.start and args.end):
        raise UserError("give --start and --end (or --video)")
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise UserError(f"--out {out}: the mask is written as PNG (use a .png name)")
    crop = parse_crop(args.crop)
    device = resolve_device(args.device)
    dtype = autocast_dtype(resolve_dtype(args.dtype, device))
    if args.video:
        start, end = read_video_pair(args.video, args.start_frame, args.end_frame)
    else:
        start, end = read_pair(args.start, args.end)

    from slotnet.model import SlotNet

    framed = FramedSlotNet(SlotNet.from_pretrained(args.checkpoint, device=device), crop, refine=refine_option(args.refine))
    model = ArrivalSelect(framed) if args.select == "arrival" else framed
    prediction = model.predict(start, end, dtype=dtype)
    x0, y0, x1, y1 = framed.last_boxes[0]
    dropped = isinstance(model, ArrivalSelect) and model.last_dropped[0]
    write_image(out, prediction.mask)  # missing parent folders are created, like mkdir -p
    if args.overlay:
        write_image(args.overlay, overlay_mask(start, prediction.mask))
    area = float(prediction.mask.mean()) * 100
    print(f"score {prediction.score:.4f} (mean slot probability), mask {prediction.mask.shape[1]}x"
          f"{prediction.mask.shape[0]}, {area:.2f}% of the image, predicted on the crop "
          f"x {x0}:{x1}, y {y0}:{y1}{', the start place taken off' if dropped else ''} -> {out}")
    return 0
