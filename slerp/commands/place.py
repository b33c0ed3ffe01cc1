"""`slerp place --scene S [--checkpoint C] --out O [mask flags] [key=value ...]`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from slerp.commands.common import EXIT_NO_TRANSFORM, add_config_arguments, add_human_source_arguments, resolve_config

MASK_FLAGS = (
    ("human_slot_mask", "human_start", "slot mask on human_start (instead of Slot-Net)"),
    ("human_object_mask", "human_start", "object mask on human_start (instead of the image difference)"),
    ("human_end_object_mask", "human_end", "object mask on human_end (instead of the image difference)"),
    ("robot_object_mask", "robot", "object mask in the robot view (instead of re-identification)"),
    ("robot_slot_mask", "robot", "demonstrated slot mask in the robot view (instead of re-identification)"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", required=True, metavar="S", help="scene folder (human_start.jpg, ..., intrinsics.json)")
    parser.add_argument("--out", required=True, metavar="O", help="output folder (result.json, overlay.jpg, masks)")
    add_human_source_arguments(parser)
    for dest, _, help_text in MASK_FLAGS:
        parser.add_argument("--" + dest.replace("_", "-"), dest=dest, metavar="PNG", default=None, help=help_text)
    add_config_arguments(parser)


def read_given_masks(args: argparse.Namespace, scene) -> dict:
    """The mask flags as bool arrays checked against their frame's size."""
    from slotnet.imageio import read_mask

    masks = {}
    for dest, frame, _ in MASK_FLAGS:
        path = getattr(args, dest, None)
        masks[dest] = None if path is None else read_mask(Path(path), scene.shape(frame))
    return masks


def run(args: argparse.Namespace) -> int:
    from slerp.output import write_placement
    from slerp.place import Placer
    from slerp.scene import load_scene

    cfg = resolve_config(args)
    scene = load_scene(args.scene, allow_missing_depth=cfg.depth.backend != "sensor", human_source=args.human_source,
                       video_cfg=cfg, human_video=args.human_video, human_depth=args.human_depth)
    masks = read_given_masks(args, scene)
    placer = Placer(cfg, args.checkpoint)
    placement = placer.place(scene, **masks)
    result = write_placement(placement, scene, args.out, float(cfg.output.overlay_alpha))
    for reason in placement.backend_reasons:
        print(reason)
    for index, slot in enumerate(result["slots"]):
        state = "transform" if slot["transform"] is not None else f"no transform ({slot['reason']})"
        print(f"slot {index}: score {slot['score']:.3f}, {slot['inliers']} inliers, {state}")
    if placement.video is not None:
        print(f"video: start frame {placement.video['start_frame']}, end frame {placement.video['end_frame']} "
              f"of {placement.video['frames']}")
    print(f"wrote {Path(args.out) / 'result.json'} and overlay.jpg")
    if not any(slot["transform"] is not None for slot in result["slots"]):
        print(f"error: no slot got a transform ({result['slots'][0]['reason'] if result['slots'] else 'no slot'})", file=sys.stderr)
        return EXIT_NO_TRANSFORM
    return 0
