"""`datagen preview DIR --out sheet.png [--count N] [--split S]`: start | end | slot overlay rows."""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", type=Path, metavar="DIR", help="a datagen output folder (or shards)")
    parser.add_argument("--out", required=True, type=Path, metavar="PNG", help="contact sheet to write (.png or .jpg)")
    parser.add_argument("--count", type=int, default=8, help="samples (rows) on the sheet")
    parser.add_argument("--tile", type=int, default=256, help="side of one panel, px")
    parser.add_argument("--split", choices=("train", "val", "test"), help="only this split")


def run(args: argparse.Namespace) -> int:
    from datagen.preview import contact_sheet
    from slotnet.errors import UserError
    from slotnet.imageio import write_image

    if args.count < 1 or args.tile < 16:
        raise UserError("--count must be >= 1 and --tile >= 16")
    sheet = contact_sheet(args.folder, args.count, args.tile, args.split)
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)  # like mkdir -p
    except OSError as err:
        raise UserError(f"--out {args.out}: cannot create folder {args.out.parent} ({err.strerror})") from None
    write_image(args.out, sheet)
    print(f"datagen: preview of {sheet.shape[0] // args.tile} samples -> {args.out}")
    return 0
