"""Slot-Net's slot IoU on the human start/end stills of ``slerp benchmark`` scenes, per setting.

    slerp benchmark --out B --setting view --n 20 --seed 5000      # (and background, occupancy)
    python -m benchmarks.scene3d_slot_iou --scenes B [--scenes B2 ...] --checkpoint RUN/final [--crop both] [--json FILE]

Each scene folder (one holding ``gt.json``) gives one pair: ``human_start.jpg`` / ``human_end.jpg``,
the stills ``slerp place`` reads, with ground truth ``gt.json``'s ``human_masks.slot_mask`` (the
demonstrated slot on the start frame). The pairs are linked into a temporary plain folder
(``KEY.start.jpg``, ``KEY.end.jpg``, ``KEY.mask.png``, ``KEY.objmask.png``, ``KEY.json`` with the
setting as its task) and scored by :func:`slotnet.evaluate.evaluate`, the code behind ``slotnet
evaluate``: the same metrics (mean over images, %) and baselines. ``objmask`` is the pick object on
the END still (``human_masks.end_object_mask``), as datagen's ``objmask.png`` is, so the object-mask
row is the object resting in the slot. Without --checkpoint only the baselines are reported. ``--crop
change`` scores each checkpoint on the crop around the start/end change (:mod:`slotnet.framing`, as
``slotnet predict --crop change`` and slerp's Slot-Net call), ``both`` gives both rows.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
from pathlib import Path
from typing import Any

from slotnet.errors import UserError, cli_entry
from slotnet.fsutil import read_json_object

BASELINES = ("image-diff", "object-mask", "arrival-region")
STILLS = {"start.jpg": "human_start.jpg", "end.jpg": "human_end.jpg"}


def scene_folders(root: str | Path) -> list[Path]:
    """The scene folders of ``root``: itself when it holds gt.json, else its subfolders that do (sorted)."""
    root = Path(root)
    if (root / "gt.json").is_file():
        return [root]
    if not root.is_dir():
        raise UserError(f"--scenes {root}: not a folder")
    folders = sorted(p for p in root.iterdir() if (p / "gt.json").is_file())
    if not folders:
        raise UserError(f"--scenes {root}: no scene folder (a folder with gt.json) in it")
    return folders


def _read_gt(folder: Path) -> dict[str, Any]:
    path = folder / "gt.json"
    gt = read_json_object(path)
    masks = gt.get("human_masks")
    if not isinstance(masks, dict) or not isinstance(masks.get("slot_mask"), str):
        raise UserError(f"{path}: field human_masks.slot_mask is missing")
    if not isinstance(gt.get("setting"), str):
        raise UserError(f"{path}: field setting is missing")
    return gt


def link_scene(folder: Path, key: str, stage: Path) -> str:
    """Link one scene's stills and masks into ``stage`` as plain-folder sample ``key``; returns its setting."""
    gt = _read_gt(folder)
    masks = gt["human_masks"]
    files = {**STILLS, "mask.png": masks["slot_mask"]}
    if isinstance(masks.get("end_object_mask"), str):
        files["objmask.png"] = masks["end_object_mask"]
    for suffix, name in files.items():
        source = (folder / name).resolve()
        if not source.is_file():
            raise UserError(f"{folder / 'gt.json'}: {name} (for {suffix}) does not exist")
        (stage / f"{key}.{suffix}").symlink_to(source)
    (stage / f"{key}.json").write_text(json.dumps({"task": gt["setting"], "scene": str(folder)}) + "\n")
    return str(gt["setting"])


def stage_scenes(roots: list[str], stage: Path) -> dict[str, int]:
    """Every scene of ``roots`` into the plain folder ``stage``; returns the scene count per setting."""
    counts: dict[str, int] = {}
    index = 0
    for root in roots:
        for folder in scene_folders(root):
            key = f"s{index:05d}_" + re.sub(r"[^A-Za-z0-9_-]", "_", folder.name)  # keys carry no dots
            setting = link_scene(folder, key, stage)
            counts[setting] = counts.get(setting, 0) + 1
            index += 1
    return counts


def setting_table(result: dict[str, Any], settings: list[str]) -> dict[str, dict[str, float | None]]:
    """``{method: {setting: iou, ..., "all": iou}}`` (IoU in %) from an evaluate result on one folder."""
    (entry,) = result["datasets"].values()
    table: dict[str, dict[str, float | None]] = {}
    for name in result["methods"]:
        scores = entry["methods"].get(name)
        if scores is None:
            continue
        row = {s: scores.get("per_task", {}).get(s, {}).get("iou") for s in settings}
        row["all"] = scores["iou"]
        table[name] = row
    return table


def format_setting_table(table: dict[str, dict[str, float | None]], counts: dict[str, int]) -> str:
    columns = [*sorted(counts), "all"]
    total = sum(counts.values())
    header = ["method"] + [f"{c} (n={counts[c] if c in counts else total})" for c in columns]
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * len(columns)]
    for name, row in table.items():
        lines.append("| " + " | ".join([name] + ["-" if row.get(c) is None else f"{row[c]:.1f}" for c in columns]) + " |")
    return "\n".join(lines)


CROPS = {"none": ("none",), "change": ("change",), "arrival": ("arrival",), "both": ("none", "change"),
         "all": ("none", "change", "arrival")}
SELECTS = {"all": ("all",), "arrival": ("arrival",), "both": ("all", "arrival")}
REFINES = {"guided": ("guided",), "none": ("none",), "both": ("none", "guided")}


def add_row_arguments(parser: argparse.ArgumentParser) -> None:
    """``--crop``, ``--select`` and ``--refine``: which Slot-Net rows :func:`checkpoint_rows` makes per checkpoint
    (this script's and ``benchmarks.devset.report``'s)."""
    parser.add_argument("--crop", choices=sorted(CROPS), default="none",
                        help="Slot-Net on the whole frame (none), on the crop around the change or the arrival region "
                             "(slotnet.framing), both (none and change) or all three rows")
    parser.add_argument("--select", choices=sorted(SELECTS), default="all",
                        help="Slot-Net's whole mask (all), taken off the object's start place (arrival: slotnet/arrival.py), or both rows")
    parser.add_argument("--refine", choices=sorted(REFINES), default="guided",
                        help="Slot-Net's mask snapped to the start image's edges (guided, slotnet/refine.py), as the model "
                             "gives it (none), or both rows")


def row_modes(args: argparse.Namespace) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """The crops, selects and refine modes that :func:`add_row_arguments`' options ask for."""
    return CROPS[args.crop], SELECTS[args.select], REFINES[args.refine]


def checkpoint_rows(checkpoints: list[str], crops: tuple[str, ...], device: str,
                    selects: tuple[str, ...] = ("all",), refines: tuple[str, ...] = ("guided",)) -> list[Any]:
    """What evaluate takes for each checkpoint, crop, select (:mod:`slotnet.arrival`) and refine mode
    (:mod:`slotnet.refine`): the folder itself (no crop, the whole mask, refined as by default, for a model trained
    on whole frames), or a named framed model (``crop=none`` is the whole frame also for a model trained on
    crops, which evaluate would frame as it was trained)."""
    from slotnet.arrival import ArrivalSelect
    from slotnet.framing import FramedSlotNet
    from slotnet.model import SlotNet
    from slotnet.refine import RefineSettings

    rows: list[Any] = []
    for checkpoint in checkpoints:
        loaded = SlotNet.from_pretrained(checkpoint, device=device)
        for crop in crops:
            for select in selects:
                for refine in refines:
                    if crop == "none" and select == "all" and refine == "guided" and loaded.framing == "none":
                        rows.append(checkpoint)  # evaluate's own row: the whole frame, as the model was trained
                        continue
                    name = f"{Path(checkpoint).resolve().parent.name}/{Path(checkpoint).name} crop={crop}"
                    model: Any = FramedSlotNet(loaded, crop, refine=RefineSettings.from_mapping({"mode": refine}))
                    if select == "arrival":
                        name, model = f"{name} select=arrival", ArrivalSelect(model)
                    rows.append((f"{name} refine=none" if refine == "none" else name, model))
    return rows


def measure(roots: list[str], checkpoints: list[str], device: str = "cpu",
            batch_size: int | None = None, crops: tuple[str, ...] = ("none",),
            selects: tuple[str, ...] = ("all",), refines: tuple[str, ...] = ("guided",)) -> tuple[str, dict[str, Any]]:
    """Score ``checkpoints`` (once per crop mode and select) and the baselines on every scene of ``roots``;
    returns (table text, JSON payload)."""
    from slotnet.evaluate import evaluate

    with tempfile.TemporaryDirectory(prefix="scene3d_slot_iou_") as tmp:
        stage = Path(tmp)
        counts = stage_scenes(roots, stage)
        rows = checkpoint_rows(checkpoints, crops, device, selects, refines)
        result = evaluate([str(stage)], checkpoints=rows, baselines=list(BASELINES), split="test",
                          batch_size=batch_size, device=device)
    skipped = next(iter(result["datasets"].values()))["skipped"]
    if skipped["count"]:
        print(f"note: {skipped['count']} scenes skipped, first: {skipped['samples'][0]}", file=sys.stderr)
    table = setting_table(result, sorted(counts))
    return format_setting_table(table, counts), {"iou": table, "counts": counts, "scenes": roots, "evaluate": result}


@cli_entry
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", action="append", required=True, metavar="DIR",
                        help="a slerp benchmark --out folder, or one scene folder (repeatable)")
    parser.add_argument("--checkpoint", action="append", default=[], help="Slot-Net checkpoint folder (repeatable)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch-size", type=int, default=None)
    add_row_arguments(parser)
    parser.add_argument("--json", default=None, help="also write the table and evaluate's result as JSON")
    args = parser.parse_args(argv)
    text, payload = measure(args.scenes, args.checkpoint, args.device, args.batch_size, *row_modes(args))
    print("slot IoU (%) on the human start frames, per setting")
    print(text)
    if args.json:
        from slotnet.fsutil import atomic_write_text

        atomic_write_text(args.json, json.dumps(payload, indent=1, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
