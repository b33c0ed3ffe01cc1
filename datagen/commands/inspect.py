"""`datagen inspect DIR [--decode]`: check shards vs manifest (sha256, counts, fields); exit 2 on a problem."""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", type=Path, metavar="DIR", help="a datagen output folder")
    parser.add_argument("--decode", action="store_true", help="also decode every sample and check sizes and masks")


def run(args: argparse.Namespace) -> int:
    from datagen.inspection import inspect_build

    report = inspect_build(args.folder, decode=args.decode)
    splits = ", ".join(f"{k} {v}" for k, v in report.per_split.items())
    print(f"{args.folder}: OK, {report.shards} shards, {report.triplets} triplets ({splits}), skipped {report.skipped} items")
    for task, n in sorted(report.per_task.items()):
        print(f"  {task}: {n}")
    return 0
