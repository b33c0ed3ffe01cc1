"""`slerp benchmark --out DIR --setting view|background|occupancy --n N [--seed S]`."""
from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from slerp.benchmark import SETTINGS

    parser.add_argument("--out", required=True, metavar="DIR", help="folder for the scene folders (DIR/<setting>_<k>)")
    parser.add_argument("--setting", required=True, choices=SETTINGS, help="what differs between demonstration and robot view")
    parser.add_argument("--n", type=int, default=10, metavar="N", help="number of scenes")
    parser.add_argument("--seed", type=int, default=0, help="base seed (each scene derives its own)")


def run(args: argparse.Namespace) -> int:
    from slerp.benchmark import build_benchmark
    from slotnet.errors import UserError

    if args.n < 1:
        raise UserError(f"--n must be >= 1, got {args.n}")
    summaries = build_benchmark(args.out, args.setting, args.n, args.seed)
    resumed = sum(1 for s in summaries if s.get("resumed"))
    print(f"wrote {len(summaries) - resumed} scene folders under {args.out} ({resumed} already there)")
    return 0
