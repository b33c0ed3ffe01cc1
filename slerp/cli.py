"""`slerp` command line: place, benchmark, evaluate, backends.

Each subcommand lives in ``slerp.commands.<name>`` with ``add_arguments(parser)`` and
``run(args) -> int``; only the chosen one is imported (``slotnet.cli_common.dispatch``).
"""
from __future__ import annotations

import sys

from slotnet.cli_common import Command, dispatch
from slotnet.errors import cli_entry

COMMANDS = {
    "place": Command("slerp.commands.place", "one scene folder -> the object and slot masks and one 6-DoF transform per slot"),
    "benchmark": Command("slerp.commands.benchmark", "write synthetic RGB-D scene folders with exact ground truth"),
    "evaluate": Command("slerp.commands.evaluate", "run place on every scene folder and print the paper's Table 1 metrics"),
    "backends": Command("slerp.commands.backends", "list the backends of every stage and whether they can run here"),
}


@cli_entry
def main(argv: list[str] | None = None) -> int:
    return dispatch("slerp", "SLeRP placement: one human demonstration -> 6-DoF placements in the robot view", COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
