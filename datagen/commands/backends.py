"""`datagen backends [--config YAML] [key=value ...]`: every stage's backends, whether each can run
here and why, and what ``auto`` picks."""
from __future__ import annotations

import argparse
from pathlib import Path

DEFAULTS = Path(__file__).resolve().parents[1] / "defaults.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, metavar="YAML", help="YAML with datagen keys")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="dotted config overrides (e.g. removal.model=DIR)")


def run(args: argparse.Namespace) -> int:
    from datagen.pipeline import REGISTRIES, source_context
    from datagen.pipeline.stages import resolve_source
    from slotnet.config import load_config
    from slotnet.errors import UserError

    cfg = load_config(DEFAULTS, args.config, args.overrides)
    try:
        source = resolve_source(cfg)  # source.backend, or the backends of source.mix
        source_line, context = source.reason, source_context(source.name)
    except UserError as err:
        source_line, context = f"source: {err}", {}
    for stage, registry in REGISTRIES.items():
        ctx = {} if stage == "source" else context
        try:
            choice = source_line if stage == "source" else registry.resolve(cfg[stage].backend, cfg, ctx)[1]
        except UserError as err:
            choice = f"{stage}: {err}"
        print(choice)
        for st in registry.statuses(cfg, ctx):
            mark = "yes" if st.available else "no "
            auto = "" if st.auto else " (never auto)"
            print(f"  {mark} {st.name:<11} priority {st.priority:>4}{auto}: {st.reason}")
    return 0
