"""`slotnet` command line: init, predict, export, evaluate.

Each subcommand lives in its own module under ``slotnet.commands`` exposing
``add_arguments(parser)`` and ``run(args) -> int``; it is imported only when used, so
``slotnet --help`` stays fast.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from slotnet.errors import cli_entry

COMMANDS = {
    "init": ("slotnet.commands.init", "write a Slot-Net checkpoint from SAM weights (HF folder or original .pth)"),
    "predict": ("slotnet.commands.predict", "predict the slot mask for a start/end pair or a video"),
    "export": ("slotnet.commands.export", "export a checkpoint to ONNX or safetensors"),
    "evaluate": ("slotnet.commands.evaluate", "slot IoU/F1 table of Slot-Net checkpoints and baselines"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="slotnet", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_text, description=help_text)
        sp.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(sp)
    return parser


@cli_entry
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # Import only the chosen subcommand's module to build its parser (fast --help of one command).
    if argv and argv[0] in COMMANDS:
        module = importlib.import_module(COMMANDS[argv[0]][0])
        parser = argparse.ArgumentParser(prog=f"slotnet {argv[0]}", description=COMMANDS[argv[0]][1])
        module.add_arguments(parser)
        args = parser.parse_args(argv[1:])
        return int(module.run(args) or 0)
    args = build_parser().parse_args(argv)
    return int(importlib.import_module(args._module).run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
