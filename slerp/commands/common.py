"""Arguments shared by ``slerp place`` and ``slerp evaluate``: checkpoint, config, overrides."""
from __future__ import annotations

import argparse
from typing import Any

from slerp.place import DEFAULTS
from slotnet.config import load_config


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", metavar="C", default=None, help="Slot-Net checkpoint folder or hub id (slot mask on human_start)")
    parser.add_argument("--config", metavar="YAML", default=None, help="a YAML file over slerp/defaults.yaml")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="dotted overrides of slerp/defaults.yaml")


EXIT_NO_TRANSFORM = 3  # `slerp place` ran, but no slot got a placement transform


def add_human_source_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--human-source", choices=["auto", "stills", "video"], default="auto",
                        help="the human frames: the stills human_start/human_end, the video human.mp4 + human_depth/, "
                             "or auto (the stills when present)")
    parser.add_argument("--human-video", metavar="V", default=None, help="a human RGB-D video elsewhere (with --human-depth)")
    parser.add_argument("--human-depth", metavar="DIR", default=None, help="its depth folder: one uint16 mm PNG per frame")


def resolve_config(args: argparse.Namespace) -> Any:
    return load_config(DEFAULTS, args.config, args.overrides)
