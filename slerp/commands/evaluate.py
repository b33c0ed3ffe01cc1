"""`slerp evaluate --scenes DIR [--checkpoint C] --json J [--human-masks predicted|given] [--out O] [key=value ...]`."""
from __future__ import annotations

import argparse
from pathlib import Path

from slerp.commands.common import add_config_arguments, resolve_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenes", required=True, metavar="DIR", help="a scene folder or a folder of scene folders (each with gt.json)")
    parser.add_argument("--json", required=True, metavar="J", help="write the metrics (per setting, overall, per scene) here")
    parser.add_argument("--human-masks", choices=["predicted", "given", "slot"], default="predicted",
                        help="human-frame masks: predicted (Slot-Net + image difference), given (all three from gt.json "
                             "human_masks), slot (only the slot mask from gt.json, the object masks from the difference)")
    parser.add_argument("--out", metavar="O", default=None, help="also write every scene's placement into O/<scene>")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_config_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from slerp.evaluate import evaluate_scenes, find_scenes, format_table
    from slotnet.errors import UserError
    from slotnet.evaluate import write_json

    cfg = resolve_config(args)
    if args.checkpoint is None and args.human_masks == "predicted":
        raise UserError("--checkpoint is required unless --human-masks given (the slot mask on human_start comes from Slot-Net)")
    scenes = find_scenes(args.scenes)
    if not scenes:
        raise UserError(f"--scenes {args.scenes}: no scene folder with a gt.json found")
    result = evaluate_scenes(scenes, cfg, args.checkpoint, args.human_masks, Path(args.out) if args.out else None,
                             progress=not args.quiet)
    if not result["scenes"]:
        raise UserError(f"--scenes {args.scenes}: every scene was skipped ({result['skipped']['scenes'][0]['reason']})")
    json_path = Path(args.json)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    write_json(json_path, result)
    print(format_table(result))
    print(f"wrote {json_path}")
    return 0
