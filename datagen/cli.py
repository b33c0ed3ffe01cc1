"""`datagen` command line: build, preview, inspect, backends, export-coco.

Each subcommand lives in its own module under ``datagen.commands`` exposing
``add_arguments(parser)`` and ``run(args) -> int``; only the chosen one is imported, so
``datagen --help`` stays fast and heavy backends load only when used.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from slotnet.errors import cli_entry

COMMANDS = {
    "build": ("datagen.commands.build", "build (or resume) synthetic triplet shards for one or more tasks"),
    "preview": ("datagen.commands.preview", "contact sheet of a build: start | end | slot overlay"),
    "inspect": ("datagen.commands.inspect", "check the shards of a build against its manifest and print the counts"),
    "backends": ("datagen.commands.backends", "list each stage's backends and whether they can run here"),
    "export-coco": ("datagen.commands.export_coco", "write procedural sources as COCO json + images (the format of --source coco:FILE)"),
}


class OneLineParser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr and exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        print(f"error: {self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def _sub_parser(name: str) -> argparse.ArgumentParser:
    module_name, help_text = COMMANDS[name]
    parser = OneLineParser(prog=f"datagen {name}", description=help_text)
    importlib.import_module(module_name).add_arguments(parser)
    parser.set_defaults(_module=module_name)
    return parser


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser (lists the commands without importing them)."""
    parser = OneLineParser(prog="datagen", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


@cli_entry
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in COMMANDS:
        try:
            parser = _sub_parser(argv[0])
        except ImportError as err:
            print(f"error: datagen {argv[0]} is not available: {err}", file=sys.stderr)
            return 2
        args = parser.parse_args(argv[1:])
        return int(importlib.import_module(args._module).run(args) or 0)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    return 0  # unreachable: known commands are handled above


if __name__ == "__main__":
    sys.exit(main())
