"""The dev-set tables: Slot-Net, image-diff and object-mask IoU per style and per hard-case kind.

    python -m benchmarks.devset.report --data DIR [--checkpoint RUN/final ...] [--crop none|change|both]
        [--select all|arrival|both] [--json FILE]

Runs :func:`slotnet.evaluate.evaluate` (the code behind ``slotnet evaluate``) on the dev set. Each
sample's task is ``devset_<style>`` (generator 1) or ``devset_<style>_<hard case>`` (generator 2),
so evaluate's per-task means are regrouped here, weighted by their counts: per style (removal,
video, and ``all``, the mean over every sample) and, for generator 2, per hard case (each kind over
both styles, and each style/kind pair). Without --checkpoint only the baselines are reported. ``--crop
change`` scores each checkpoint on the crop around the start/end change (:mod:`slotnet.framing`), ``both``
gives both rows, as in :mod:`benchmarks.scene3d_slot_iou`.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from benchmarks.devset.compose import STYLES
from benchmarks.scene3d_slot_iou import add_row_arguments, checkpoint_rows, row_modes
from slotnet.errors import UserError, cli_entry

Table = dict[str, dict[str, float | None]]


def split_task(task: str) -> tuple[str, str | None] | None:
    """``devset_<style>[_<kind>]`` -> (style, kind or None); None for any other task."""
    for style in STYLES:
        prefix = f"devset_{style}"
        if task == prefix:
            return style, None
        if task.startswith(prefix + "_"):
            return style, task[len(prefix) + 1:]
    return None


def _groups(task: str) -> list[str]:
    parsed = split_task(task)
    if parsed is None:
        return []
    style, kind = parsed
    return [style] if kind is None else [style, kind, f"{style}/{kind}"]


def grouped(result: dict[str, Any], spec: str) -> tuple[Table, dict[str, int]]:
    """``({method: {group: iou}}, {group: n})``: groups are styles, kinds, ``style/kind`` and ``all``."""
    entry = result["datasets"][spec]
    table: Table = {}
    counts: dict[str, int] = {}
    for name in result["methods"]:
        scores = entry["methods"].get(name)
        if scores is None:
            continue
        sums: dict[str, float] = {}
        ns: dict[str, int] = {}
        for task, task_scores in scores.get("per_task", {}).items():
            for group in _groups(task):
                n = int(task_scores["n"])
                sums[group] = sums.get(group, 0.0) + float(task_scores["iou"]) * n
                ns[group] = ns.get(group, 0) + n
        table[name] = {g: sums[g] / ns[g] for g in ns}
        table[name]["all"] = scores["iou"]
        for group, n in ns.items():
            counts[group] = max(counts.get(group, 0), n)
    counts["all"] = int(entry["n"])
    return table, counts


def format_table(table: Table, counts: dict[str, int], columns: list[str]) -> str:
    header = ["method"] + [f"{c} (n={counts.get(c, 0)})" for c in columns]
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * len(columns)]
    for name, row in table.items():
        cells = [name] + ["-" if row.get(c) is None else f"{row[c]:.1f}" for c in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def kind_columns(counts: dict[str, int]) -> tuple[list[str], list[str]]:
    """(hard-case kinds, style/kind pairs) present, in a stable order."""
    pairs = sorted(g for g in counts if "/" in g)
    kinds = sorted({g.split("/", 1)[1] for g in pairs})
    return kinds, pairs


def report(data: str, checkpoints: list[str], device: str = "cpu", batch_size: int | None = None,
           crops: tuple[str, ...] = ("none",), selects: tuple[str, ...] = ("all",),
           refines: tuple[str, ...] = ("guided",)) -> tuple[str, dict[str, Any]]:
    from slotnet.evaluate import evaluate

    rows = checkpoint_rows(checkpoints, crops, device, selects, refines)
    result = evaluate([data], checkpoints=rows, baselines=["image-diff", "object-mask", "arrival-region"], split="test",
                      batch_size=batch_size, device=device)
    table, counts = grouped(result, data)
    styled = sum(counts.get(s, 0) for s in STYLES)
    if counts["all"] and styled != counts["all"]:
        raise UserError(f"--data {data}: {counts['all']} samples but only {styled} have a task devset_removal[_KIND] "
                        "or devset_video[_KIND] (not a dev set built by build.py?)")
    text = format_table(table, counts, [*STYLES, "all"])
    kinds, pairs = kind_columns(counts)
    if kinds:
        text += "\n\nIoU (%) per hard case (both styles)\n" + format_table(table, counts, kinds)
        text += "\n\nIoU (%) per style and hard case\n" + format_table(table, counts, pairs)
    style_iou = {name: {c: row.get(c) for c in (*STYLES, "all")} for name, row in table.items()}
    payload = {"iou": style_iou, "counts": {c: counts.get(c, 0) for c in (*STYLES, "all")},
               "hard_cases": {"iou": {name: {c: row.get(c) for c in kinds + pairs} for name, row in table.items()},
                              "counts": {c: counts[c] for c in kinds + pairs}},
               "evaluate": result}
    return text, payload


@cli_entry
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="dev-set folder written by build.py")
    parser.add_argument("--checkpoint", action="append", default=[], help="Slot-Net checkpoint folder (repeatable)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch-size", type=int, default=None)
    add_row_arguments(parser)
    parser.add_argument("--json", default=None, help="also write the tables and evaluate's result as JSON")
    args = parser.parse_args(argv)
    if not Path(args.data).is_dir():
        raise UserError(f"--data {args.data}: not a folder")
    text, payload = report(args.data, args.checkpoint, args.device, args.batch_size, *row_modes(args))
    print("IoU (%) per style on " + args.data)
    print(text)
    if args.json:
        from slotnet.fsutil import atomic_write_text

        atomic_write_text(args.json, json.dumps(payload, indent=1, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
