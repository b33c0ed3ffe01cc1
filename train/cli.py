"""`train` command line. ``train slotnet --config configs/X.yaml [key=value ...]``.

Also runs as ``python -m train slotnet ...`` (so ``accelerate launch -m train slotnet ...`` works).
The resolved config (package defaults <- YAML <- dotted overrides) is written to
``<output_dir>/config.yaml``. Usage errors are one ``error:`` line and exit code 2
(:mod:`slotnet.cli_common`).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from slotnet.cli_common import Command, dispatch
from slotnet.errors import cli_entry

if TYPE_CHECKING:
    from slotnet.config import Config

DEFAULTS_YAML = Path(__file__).with_name("defaults.yaml")
DESCRIPTION = "Slot-Net training on webdataset shards (accelerate)."
COMMANDS = {
    # `train slotnet` is implemented by this module's add_arguments/run.
    "slotnet": Command("train.cli", "Train Slot-Net. Keys: see train/defaults.yaml; set them in --config or as key=value."),
}

# Exit codes of a run stopped by a signal (after its checkpoint is saved), as a shell would report.
SIGNAL_EXIT = {"SIGINT": 130, "SIGTERM": 143}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``train slotnet``."""
    parser.add_argument("--config", type=Path, default=None, help="YAML config (e.g. configs/slotnet_cpu_tiny.yaml)")
    parser.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    parser.add_argument("--quiet", action="store_true", help="no progress bar (train.progress=false)")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="dotted overrides, e.g. train.max_steps=20")


def load_train_config(config: Path | str | None, overrides: list[str]) -> "Config":
    from slotnet.config import load_config

    return load_config(DEFAULTS_YAML, config, overrides)


def run(args: argparse.Namespace) -> int:
    """``train slotnet``: resolve the config, then train (or print the config)."""
    cfg = load_train_config(args.config, list(args.overrides) + (["train.progress=false"] if args.quiet else []))
    if args.print_config:
        import yaml

        print(yaml.safe_dump(cfg.to_dict(), sort_keys=False), end="")
        return 0
    from train.loop import run_training

    result = run_training(cfg)
    if result.interrupted:
        return SIGNAL_EXIT.get(result.interrupted, 1)
    return 0


@cli_entry
def main(argv: list[str] | None = None) -> int:
    return dispatch("train", DESCRIPTION, COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
