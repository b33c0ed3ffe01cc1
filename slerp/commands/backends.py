"""`slerp backends [key=value ...]`: every stage's backends and whether they can run here."""
from __future__ import annotations

import argparse

from slerp.commands.common import resolve_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="YAML", default=None)
    parser.add_argument("overrides", nargs="*", metavar="key=value")


def run(args: argparse.Namespace) -> int:
    from slerp.depth import DEPTH
    from slerp.matching import MATCHING
    from slerp.reid import REID
    from slerp.similar import SIMILAR
    from slerp.track import TRACK

    cfg = resolve_config(args)
    for registry in (TRACK, REID, SIMILAR, MATCHING, DEPTH):
        _, reason = registry.resolve("auto", cfg)
        print(reason)
        for status in registry.statuses(cfg):
            mark = "yes" if status.available else "no "
            print(f"  {mark} {status.name:15s} priority {status.priority:4d}  {status.reason}")
    return 0
