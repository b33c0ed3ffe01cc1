"""`datagen` command line: build, preview, inspect, backends, export-coco.

Each subcommand lives in its own module under ``datagen.commands`` exposing
``add_arguments(parser)`` and ``run(args) -> int``; only the chosen one is imported, so
``datagen --help`` stays fast and heavy backends load only when used (see :mod:`slotnet.cli_common`).
"""
from __future__ import annotations

import sys

from slotnet.cli_common import Command, dispatch
from slotnet.errors import cli_entry

COMMANDS = {
    "build": Command("datagen.commands.build", "build (or resume) synthetic triplet shards for one or more tasks"),
    "preview": Command("datagen.commands.preview", "contact sheet of a build: start | end | slot overlay"),
    "inspect": Command("datagen.commands.inspect", "check the shards of a build against its manifest and print the counts"),
    "backends": Command("datagen.commands.backends", "list each stage's backends and whether they can run here"),
    "export-coco": Command("datagen.commands.export_coco",
                           "write procedural sources as COCO json + images (the format of --source coco:FILE)"),
}


@cli_entry
def main(argv: list[str] | None = None) -> int:
    return dispatch("datagen", __doc__.splitlines()[0], COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
