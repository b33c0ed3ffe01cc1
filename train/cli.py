"""`train` command line. ``train slotnet --config configs/X.yaml [key=value ...]``.

Also runs as ``python -m train slotnet ...`` (so ``accelerate launch -m train slotnet ...`` works).
The resolved config (package defaults <- YAML <- dotted overrides) is written to
``<output_dir>/config.yaml``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from slotnet.errors import cli_entry

DEFAULTS_YAML = Path(__file__).with_name("defaults.yaml")

# Exit codes of a run stopped by a signal (after its checkpoint is saved), as a shell would report.
SIGNAL_EXIT = {"SIGINT": 130, "SIGTERM": 143}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="train", description="Slot-Net training on webdataset shards (accelerate).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sp = sub.add_parser(
        "slotnet",
        help="fine-tune / train Slot-Net",
        description="Train Slot-Net. Keys: see train/defaults.yaml; set them in --config or as key=value.",
    )
    sp.add_argument("--config", type=Path, default=None, help="YAML config (e.g. configs/slotnet_cpu_tiny.yaml)")
    sp.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    sp.add_argument("overrides", nargs="*", metavar="key=value", help="dotted overrides, e.g. train.max_steps=20")
    return parser


def load_train_config(config: Path | str | None, overrides: list[str]):  # -> Config
    from slotnet.config import load_config

    return load_config(DEFAULTS_YAML, config, overrides)


@cli_entry
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    cfg = load_train_config(args.config, list(args.overrides))
    if args.print_config:
        import yaml

        print(yaml.safe_dump(cfg.to_dict(), sort_keys=False), end="")
        return 0
    from train.loop import run_training

    result = run_training(cfg)
    if result.interrupted:
        return SIGNAL_EXIT.get(result.interrupted, 1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
