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


def resolve_config(args: argparse.Namespace) -> Any:
    return load_config(DEFAULTS, args.config, args.overrides)
