"""`slerp evaluate --scenes DIR [--checkpoint C] --json J [--human-masks predicted|given|slot] [--human-source auto|stills|video]
[--stage all|demonstration] [--out O] [key=value ...]`."""
from __future__ import annotations

import argparse
from pathlib import Path

from slerp.commands.common import add_config_arguments, add_human_source_arguments, resolve_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenes", required=True, metavar="DIR", help="a scene folder or a folder of scene folders (each with gt.json)")
    parser.add_argument("--json", required=True, metavar="J", help="write the metrics (per setting, overall, per scene) here")
    parser.add_argument("--human-masks", choices=["predicted", "given", "slot"], default="predicted",
                        help="human-frame masks: predicted (Slot-Net + image difference), given (all three from gt.json "
                             "human_masks), slot (only the slot mask from gt.json, the object masks from the difference)")
    parser.add_argument("--stage", choices=["all", "demonstration"], default="all",
                        help="all: place every scene; demonstration: only the human-frame masks, scored against gt human_masks")
    add_human_source_arguments(parser)
    parser.add_argument("--out", metavar="O", default=None, help="also write every scene's placement into O/<scene>")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_config_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from slerp.evaluate import DEMO_METRICS, SLOT_METRICS, evaluate_scenes, find_scenes, format_table
    from slotnet.errors import UserError
    from slotnet.evaluate import write_json

    cfg = resolve_config(args)
    if args.checkpoint is None and args.human_masks == "predicted" and not cfg.demo.slot_from_depth:
        raise UserError("--checkpoint is required with demo.slot_from_depth=false unless --human-masks given")
    if args.human_video or args.human_depth:
        raise UserError("slerp evaluate reads each scene's own human.mp4 and human_depth/ (--human-source video)")
    scenes = find_scenes(args.scenes)
    if not scenes:
        raise UserError(f"--scenes {args.scenes}: no scene folder with a gt.json found")
    result = evaluate_scenes(scenes, cfg, args.checkpoint, args.human_masks, Path(args.out) if args.out else None,
                             human_source=args.human_source, stage=args.stage, progress=not args.quiet)
    if not result["scenes"]:
        raise UserError(f"--scenes {args.scenes}: every scene was skipped ({result['skipped']['scenes'][0]['reason']})")
    json_path = Path(args.json)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    write_json(json_path, result)
    if args.stage == "demonstration":
        print(format_table(result, metrics=DEMO_METRICS))
    else:
        print(format_table(result))
        print(format_table(result, "every slot", SLOT_METRICS))
        if result["overall"].get("human_slot_iou") is not None:
            print(format_table(result, "demonstration", DEMO_METRICS))
    print(f"wrote {json_path}")
    return 0
