"""The dev-set table: Slot-Net, image-diff and object-mask IoU per style (removal, video, all).

    python -m benchmarks.devset.report --data DIR [--checkpoint RUN/final ...] [--json FILE]

Runs :func:`slotnet.evaluate.evaluate` (the code behind ``slotnet evaluate``) on the dev set. Each
sample's task is ``devset_<style>``, so evaluate's per-task breakdown is the per-style breakdown;
``all`` is the mean over every sample. Without --checkpoint only the baselines are reported.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from benchmarks.devset.compose import STYLES
from slotnet.errors import UserError, cli_entry


def style_table(result: dict[str, Any], spec: str) -> dict[str, dict[str, float | None]]:
    """``{method: {"removal": iou, "video": iou, "all": iou}}`` (IoU in %) from an evaluate result."""
    entry = result["datasets"][spec]
    table: dict[str, dict[str, float | None]] = {}
    for name in result["methods"]:
        scores = entry["methods"].get(name)
        if scores is None:
            continue
        row: dict[str, float | None] = {}
        for style in STYLES:
            task = scores.get("per_task", {}).get(f"devset_{style}")
            row[style] = None if task is None else task["iou"]
        row["all"] = scores["iou"]
        table[name] = row
    return table


def format_style_table(table: dict[str, dict[str, float | None]], counts: dict[str, int]) -> str:
    header = ["method"] + [f"{s} (n={counts.get(s, 0)})" for s in STYLES] + [f"all (n={counts.get('all', 0)})"]
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    for name, row in table.items():
        cells = [name] + ["-" if row[c] is None else f"{row[c]:.1f}" for c in (*STYLES, "all")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report(data: str, checkpoints: list[str], device: str = "cpu", batch_size: int | None = None) -> tuple[str, dict[str, Any]]:
    from slotnet.evaluate import evaluate

    result = evaluate([data], checkpoints=checkpoints, baselines=["image-diff", "object-mask"], split="test",
                      batch_size=batch_size, device=device)
    table = style_table(result, data)
    entry = result["datasets"][data]
    first = next(iter(entry["methods"].values()), {})
    counts = {s: int(first.get("per_task", {}).get(f"devset_{s}", {}).get("n", 0)) for s in STYLES}
    counts["all"] = int(entry["n"])
    if counts["all"] and sum(counts[s] for s in STYLES) != counts["all"]:
        raise UserError(f"--data {data}: {counts['all']} samples but only {sum(counts[s] for s in STYLES)} "
                        "have task devset_removal or devset_video (not a dev set built by build.py?)")
    return format_style_table(table, counts), {"iou": table, "counts": counts, "evaluate": result}


@cli_entry
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="dev-set folder written by build.py")
    parser.add_argument("--checkpoint", action="append", default=[], help="Slot-Net checkpoint folder (repeatable)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--json", default=None, help="also write the table and evaluate's result as JSON")
    args = parser.parse_args(argv)
    if not Path(args.data).is_dir():
        raise UserError(f"--data {args.data}: not a folder")
    text, payload = report(args.data, args.checkpoint, args.device, args.batch_size)
    print("IoU (%) per style on " + args.data)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(payload, indent=1, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
