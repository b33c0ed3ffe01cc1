"""`slerp` command line: place, benchmark, evaluate, backends.

Each subcommand lives in ``slerp.commands.<name>`` with ``add_arguments(parser)`` and
``run(args) -> int``; only the chosen one is imported.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from slotnet.errors import cli_entry

COMMANDS = {
    "place": ("slerp.commands.place", "one scene folder -> the object and slot masks and one 6-DoF transform per slot"),
    "benchmark": ("slerp.commands.benchmark", "write synthetic RGB-D scene folders with exact ground truth"),
    "evaluate": ("slerp.commands.evaluate", "run place on every scene folder and print the paper's Table 1 metrics"),
    "backends": ("slerp.commands.backends", "list the backends of every stage and whether they can run here"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="slerp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_text, description=help_text)
        sp.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(sp)
    return parser


@cli_entry
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in COMMANDS:
        module = importlib.import_module(COMMANDS[argv[0]][0])
        parser = argparse.ArgumentParser(prog=f"slerp {argv[0]}", description=COMMANDS[argv[0]][1])
        module.add_arguments(parser)
        args = parser.parse_args(argv[1:])
        return int(module.run(args) or 0)
    args = build_parser().parse_args(argv)
    return int(importlib.import_module(args._module).run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
