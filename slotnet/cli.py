"""`slotnet` command line: init, predict, export, evaluate.

Each subcommand lives in its own module under ``slotnet.commands`` exposing
``add_arguments(parser)`` and ``run(args) -> int``; it is imported only when used, so
``slotnet --help`` stays fast (see :mod:`slotnet.cli_common`).
"""
from __future__ import annotations

import sys

from slotnet.cli_common import Command, dispatch
from slotnet.errors import cli_entry

COMMANDS = {
    "init": Command("slotnet.commands.init", "write a Slot-Net checkpoint from SAM weights (HF folder or original .pth)"),
    "predict": Command("slotnet.commands.predict", "predict the slot mask for a start/end pair or a video"),
    "export": Command("slotnet.commands.export", "export a checkpoint to ONNX or safetensors"),
    "evaluate": Command("slotnet.commands.evaluate", "slot IoU/F1 table of Slot-Net checkpoints and baselines"),
}


@cli_entry
def main(argv: list[str] | None = None) -> int:
    return dispatch("slotnet", __doc__.splitlines()[0], COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
