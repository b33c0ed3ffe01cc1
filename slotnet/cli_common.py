"""The one command-line dispatcher of ``datagen``, ``slotnet``, ``train`` (and ``slerp``).

    COMMANDS = {"predict": Command("slotnet.commands.predict", "predict the slot mask ...")}

    @cli_entry
    def main(argv: list[str] | None = None) -> int:
        return dispatch("slotnet", "Slot-Net command line", COMMANDS, argv)

A command module exposes ``add_arguments(parser)`` and ``run(args) -> int | None``; only the chosen
one is imported, so ``PROG --help`` stays fast and heavy dependencies load only when used.

Every usage error is one line on stderr and exit code 2, like a :class:`~slotnet.errors.UserError`
(which :func:`~slotnet.errors.cli_entry` turns into ``error: ...``): an unknown flag, a missing or
bad argument, an unknown command, no command at all.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from dataclasses import dataclass
from types import ModuleType
from typing import Mapping, NoReturn, Sequence

from slotnet.errors import EXIT_USER_ERROR


class OneLineParser(argparse.ArgumentParser):
    """argparse whose usage errors are ``error: PROG: message (see PROG --help)`` on stderr and exit code 2."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {self.prog}: {' '.join(message.split())} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_USER_ERROR)


@dataclass(frozen=True)
class Command:
    """A subcommand: the module that implements it (``add_arguments``, ``run``) and its one-line help."""

    module: str
    help: str


def command_parser(prog: str, name: str, command: Command) -> tuple[OneLineParser, ModuleType]:
    """The parser of ``PROG NAME`` (built by the command module) and that module."""
    module = importlib.import_module(command.module)
    parser = OneLineParser(prog=f"{prog} {name}", description=command.help)
    module.add_arguments(parser)
    return parser, module


def top_parser(prog: str, description: str, commands: Mapping[str, Command]) -> OneLineParser:
    """The ``PROG`` parser: lists the commands without importing them."""
    parser = OneLineParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, command in commands.items():
        sub.add_parser(name, help=command.help, add_help=False)
    return parser


def _exit_code(exit_: SystemExit) -> int:
    code = exit_.code
    return code if isinstance(code, int) else (0 if code is None else EXIT_USER_ERROR)


def dispatch(prog: str, description: str, commands: Mapping[str, Command], argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the chosen command and return its exit code.

    ``--help`` returns 0; usage errors print one ``error:`` line and return 2 (never a traceback,
    never a multi-line argparse usage block).
    """
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] in commands:
        name = args_list[0]
        try:
            parser, module = command_parser(prog, name, commands[name])
        except ImportError as err:  # an optional dependency of this command is missing
            print(f"error: {prog} {name} is not available: {err}", file=sys.stderr)
            return EXIT_USER_ERROR
        try:
            args = parser.parse_intermixed_args(args_list[1:])  # key=value overrides may follow flags
        except SystemExit as exit_:
            return _exit_code(exit_)
        return int(module.run(args) or 0)
    parser = top_parser(prog, description, commands)
    try:
        parser.parse_args(args_list)
        parser.error(f"a command is required ({', '.join(commands)})")
    except SystemExit as exit_:
        return _exit_code(exit_)
