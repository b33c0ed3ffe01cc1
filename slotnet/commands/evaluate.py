"""`slotnet evaluate`: the paper's slot-segmentation table (mean F1 and IoU, %) of checkpoints and baselines."""
from __future__ import annotations

import argparse
from pathlib import Path

from slotnet.baselines import BASELINE_NAMES, DEFAULT_DIFF_THRESHOLD
from slotnet.errors import UserError
from slotnet.refine import add_refine_argument, refine_option

EPILOG = """\
D is a datagen output folder (its --split shards), a shard path, glob or brace list
(out/test-{000000..000003}.tar), a .txt shard list, or a plain folder of KEY.start.jpg|png, KEY.end.jpg|png,
KEY.mask.png and optionally KEY.objmask.png and KEY.json. Bad samples are skipped and reported.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--data", action="append", required=True, metavar="D",
                        help="dataset to evaluate on (repeat for more columns)")
    parser.add_argument("--checkpoint", action="append", default=[], metavar="C",
                        help="Slot-Net checkpoint folder or hub id; one row slotnet:<folder name> each (repeatable)")
    parser.add_argument("--baselines", default=None, metavar="LIST",
                        help=f"comma list of {', '.join(BASELINE_NAMES)}, or none "
                             "(default: image-diff,object-mask, plus object-box when --sam is given)")
    parser.add_argument("--split", default="test", choices=("train", "val", "test"),
                        help="split of a datagen output folder (default test)")
    parser.add_argument("--json", default=None, metavar="FILE", help="write the results as JSON")
    parser.add_argument("--markdown", default=None, metavar="FILE", help="write the table(s) as markdown")
    parser.add_argument("--worst", type=int, default=0, metavar="K",
                        help="keep the K lowest-IoU cases of one method (default 16 with --sheet)")
    parser.add_argument("--sheet", default=None, metavar="PNG",
                        help="contact sheet of the worst cases: start | diff | prediction | ground truth")
    parser.add_argument("--sheet-method", default=None, metavar="NAME",
                        help="method whose worst cases are kept (default: first Slot-Net, else first baseline)")
    parser.add_argument("--batch-size", type=int, default=None, metavar="N",
                        help="pairs per Slot-Net/SAM encoder call (default: 8 up to 512 px inputs, 1 above)")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N (Slot-Net and SAM)")
    parser.add_argument("--dtype", default="fp32",
                        help="Slot-Net inference precision: fp32, bf16 (emulated and slow on a CPU without native bf16) or auto")
    parser.add_argument("--sam", default=None, metavar="DIR", help="transformers SAM folder or hub id for the object-box baseline")
    parser.add_argument("--diff-threshold", type=int, default=DEFAULT_DIFF_THRESHOLD, metavar="T",
                        help=f"image-diff: gray |start - end| > T (default {DEFAULT_DIFF_THRESHOLD})")
    add_refine_argument(parser)
    parser.add_argument("--workers", type=int, default=2, metavar="N", help="decode threads (0: decode inline)")
    parser.add_argument("--quiet", action="store_true", help="print only the table")


def _file_in_the_way(path: str | None) -> Path | None:
    """The first existing non-folder among the parents of ``path`` (None when it can be created)."""
    if path is None:
        return None
    for parent in Path(path).parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def run(args: argparse.Namespace) -> int:
    from slotnet import evaluate as ev
    from slotnet.fsutil import atomic_write_text

    # Output files are written atomically; missing parent folders are created (mkdir -p). Fail
    # before a long evaluation on a path that can never be written.
    for path, option in ((args.json, "--json"), (args.markdown, "--markdown"), (args.sheet, "--sheet")):
        blocking = _file_in_the_way(path)
        if blocking is not None:
            raise UserError(f"{option} {path}: {blocking} is a file, not a folder")
    if args.sheet is not None and Path(args.sheet).suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise UserError(f"--sheet {args.sheet}: use a .png or .jpg file name")
    if args.worst < 0:
        raise UserError(f"--worst {args.worst}: must be 0 or more")
    result = ev.evaluate(
        args.data,
        checkpoints=args.checkpoint,
        baselines=args.baselines,
        split=args.split,
        batch_size=args.batch_size,
        device=args.device,
        dtype=args.dtype,
        sam=args.sam,
        diff_threshold=args.diff_threshold,
        worst=args.worst,
        sheet=args.sheet,
        sheet_method=args.sheet_method,
        workers=args.workers,
        echo=not args.quiet,
        refine=refine_option(args.refine),
    )
    print(ev.format_table(result))
    tasks = ev.format_task_tables(result)
    if tasks:
        print()
        print(tasks)
    notes = ev.format_notes(result)
    if notes and not args.quiet:
        print()
        print(notes)
    if args.json is not None:
        ev.write_json(args.json, result)
    if args.markdown is not None:
        atomic_write_text(args.markdown, ev.format_markdown(result))
    return 0
