"""Slot-segmentation evaluation: the paper's table of mean F1 and IoU, baselines and Slot-Net rows.

Python API (also used by train's validation)::

    from slotnet.evaluate import evaluate
    result = evaluate(["out/egg"], checkpoints=["runs/a/final"], baselines=["image-diff", "object-mask"])
    result["datasets"]["out/egg"]["methods"]["slotnet:final"]["iou"]   # mean IoU over images, in %

The result is the JSON contract of ``slotnet evaluate --json``::

    {"datasets": {"<data spec as given>": {"n": N, "methods": {"image-diff": {"iou": .., "f1": ..,
        "precision": .., "recall": .., "n": .., "per_task": {...}}, "slotnet:NAME": {...}},
        "notes": [...], "skipped": {"count": k, "samples": [...]}}},
     "methods": {"image-diff": {"label": .., "kind": "baseline", ...}, "slotnet:NAME": {"prompt": ..}},
     "notes": [...], "worst": [...]}

Scores per image come from :func:`slotnet.metrics.mask_scores` (both empty = 1); the figures are
means over images in percent. Data is streamed (see :mod:`slotnet.datasets`); Slot-Net runs on
batches of ``batch_size`` samples. The worst cases (lowest IoU) of ONE method go to the contact
sheet: ``sheet_method`` if given, else the first Slot-Net checkpoint, else the first baseline.
"""
from __future__ import annotations

import heapq
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Iterator, Sequence

import cv2
import numpy as np

from slotnet.baselines import DEFAULT_DIFF_THRESHOLD, Method, build_baseline, parse_baselines
from slotnet.datasets import EvalSample, SkipReport, describe_data, iter_samples, manifest_count
from slotnet.devices import resolve_device
from slotnet.errors import UserError
from slotnet.fsutil import atomic_write_json
from slotnet.hub import parse_hub_id, resolve
from slotnet.imageio import decode_image, to_gray
from slotnet.metrics import METRIC_NAMES, MeanScores, mask_scores
from slotnet.progress import progress_bar
from slotnet.sheet import DEFAULT_CELL, SheetRow, mask_thumbnail, thumbnail, write_sheet

if TYPE_CHECKING:
    from slotnet.refine import RefineSettings

SLOTNET_PREFIX = "slotnet:"


class SlotNetMethod:
    """A Slot-Net checkpoint as a table row named ``slotnet:<checkpoint folder name>``."""

    needs_color = True
    needs_gray = False
    needs_objmask = False

    def __init__(self, model: Any, name: str, checkpoint: str | None = None,
                 dtype: Any = None, batch_size: int | None = None) -> None:
        self.model = model
        self.name = name
        self.prompt = str(model.prompt)
        self.dtype = dtype
        self.batch_size = batch_size
        crop = getattr(model, "crop", "none")
        crop = crop if isinstance(crop, str) else "box"
        refine = getattr(getattr(model, "refine", None), "mode", "none")  # a bare SlotNet row is not refined
        details = [f"prompt={self.prompt}"] + ([f"crop={crop}"] if crop != "none" else [])
        details += ["refine=none"] if refine == "none" else []
        self.label = f"{name} ({', '.join(details)})"
        self.info: dict[str, Any] = {"kind": "slotnet", "prompt": self.prompt, "checkpoint": checkpoint,
                                     "image_size": int(model.image_size), "crop": crop, "refine": refine}

    def predict(self, batch: Sequence[EvalSample]) -> list[np.ndarray | None]:
        starts = [sample.start for sample in batch]
        ends = [sample.end for sample in batch]
        predictions = self.model.predict_batch(starts, ends, dtype=self.dtype, batch_size=self.batch_size)
        return [prediction.mask for prediction in predictions]


def load_slotnet_methods(checkpoints: Sequence[Any], device: str = "cpu", dtype: str | None = None,
                         batch_size: int | None = None, refine: "RefineSettings | None" = None) -> list[SlotNetMethod]:
    """Checkpoint folders (or loaded models, or ``(name, model)`` pairs) -> Slot-Net rows.

    Two folders with the same name (``a/final``, ``b/final``) get ``slotnet:a/final``, ``slotnet:b/final``.
    """
    from slotnet.devices import autocast_dtype, resolve_dtype

    torch_dtype = autocast_dtype(resolve_dtype(dtype or "fp32", device))
    entries: list[tuple[str, Any, str | None]] = []
    for item in checkpoints:
        if isinstance(item, (str, Path)):
            path = Path(resolve(item, "--checkpoint"))  # a folder, or a hub id (its snapshot folder)
            if not path.is_dir():
                raise UserError(f"--checkpoint {item}: not a folder (a Slot-Net checkpoint is a folder with config.json)")
            from slotnet.framing import FramedSlotNet
            from slotnet.model import SlotNet

            # the crop it was trained on (none: the whole frame), the mask refined (``refine``: slotnet.refine's
            # RefineSettings, None: slotnet/defaults.yaml's)
            model = FramedSlotNet(SlotNet.from_pretrained(path, device=device), "auto", refine=refine)
            hub_id = parse_hub_id(str(item)) if not Path(item).exists() else None
            entries.append((hub_id.repo_id if hub_id else path.resolve().name or str(path), model, str(item)))
        elif isinstance(item, tuple) and len(item) == 2:
            entries.append((str(item[0]), item[1], None))
        else:
            entries.append(("model", item, None))
    names = [name for name, _, _ in entries]
    methods = []
    for (name, model, checkpoint) in entries:
        if names.count(name) > 1 and checkpoint is not None:
            resolved = Path(checkpoint).resolve()
            name = f"{resolved.parent.name}/{resolved.name}"
        full = SLOTNET_PREFIX + name
        if any(m.name == full for m in methods):
            raise UserError(f"--checkpoint: two checkpoints would both be called {full}")
        methods.append(SlotNetMethod(model, full, checkpoint, torch_dtype, batch_size))
    return methods


# ------------------------------------------------------------------------------------------ worst cases


@dataclass(order=True)
class _Case:
    sort_key: tuple[float, int]
    dataset: str = field(compare=False)
    key: str = field(compare=False)
    origin: str = field(compare=False)
    iou: float = field(compare=False)
    task: str | None = field(compare=False)
    row: SheetRow | None = field(compare=False, default=None)
    start_bytes: bytes = field(compare=False, default=b"")
    start_thumb: np.ndarray | None = field(compare=False, default=None)


class WorstCases:
    """Keeps the ``k`` lowest-IoU cases (ties: earlier samples win) with their sheet thumbnails."""

    def __init__(self, k: int, thumbnails: bool, cell: int = DEFAULT_CELL) -> None:
        self.k = k
        self.thumbnails = thumbnails
        self.cell = cell
        self.heap: list[_Case] = []  # min-heap on (-iou, -seq): heap[0] is the best case kept
        self.seq = 0

    def offer(self, dataset: str, sample: EvalSample, prediction: np.ndarray, iou: float) -> None:
        self.seq += 1
        if self.k <= 0:
            return
        sort_key = (-iou, -self.seq)
        if len(self.heap) >= self.k and sort_key <= self.heap[0].sort_key:
            return  # not worse than the best case kept
        case = _Case(sort_key, dataset, sample.key, sample.origin, iou, sample.task)
        if self.thumbnails:
            gray_start = sample.start_gray if sample.start_gray is not None else to_gray(sample.start)
            gray_end = sample.end_gray if sample.end_gray is not None else to_gray(sample.end)
            diff = cv2.absdiff(gray_start, gray_end)
            if sample.start is not None:
                case.start_thumb = thumbnail(sample.start, self.cell)
            else:  # gray-only decode: keep the encoded start, decode it in colour when rendering
                case.start_bytes = sample.start_bytes
            case.row = SheetRow("", np.empty(0), thumbnail(diff, self.cell),
                                mask_thumbnail(prediction, self.cell), mask_thumbnail(sample.slot_mask, self.cell))
        if len(self.heap) >= self.k:
            heapq.heapreplace(self.heap, case)
        else:
            heapq.heappush(self.heap, case)

    def cases(self) -> list[_Case]:
        """Worst first."""
        return sorted(self.heap, key=lambda c: (c.iou, -c.sort_key[1]))

    def rows(self, method: str) -> list[SheetRow]:
        rows = []
        for case in self.cases():
            assert case.row is not None
            start = case.start_thumb
            if start is None:
                start = thumbnail(decode_image(case.start_bytes, f"{case.origin}:{case.key} start"), self.cell)
            title = f"{case.dataset} | {case.key} | {method} IoU {100 * case.iou:.1f}"
            rows.append(SheetRow(title, start, case.row.diff, case.row.prediction, case.row.ground_truth))
        return rows


# ------------------------------------------------------------------------------------------- evaluation


def _batches(samples: Iterable[EvalSample], size: int) -> Iterator[list[EvalSample]]:
    batch: list[EvalSample] = []
    for sample in samples:
        batch.append(sample)
        if len(batch) >= size:
            yield batch
            batch = []
    if batch:
        yield batch


def _finite(value: float) -> float | None:
    return None if isinstance(value, float) and math.isnan(value) else value


def _summary(mean: MeanScores) -> dict[str, Any]:
    out: dict[str, Any] = {name: _finite(value) for name, value in mean.summary().items() if name in METRIC_NAMES}
    out["n"] = mean.count
    tasks = mean.task_summaries()
    if tasks:
        out["per_task"] = {task: {k: _finite(v) for k, v in s.items()} for task, s in tasks.items()}
    return out


def evaluate_dataset(
    spec: str,
    methods: Sequence[Method],
    split: str = "test",
    batch_size: int | None = None,
    workers: int = 2,
    worst: WorstCases | None = None,
    worst_method: str | None = None,
    echo: bool = False,
) -> dict[str, Any]:
    """Evaluate ``methods`` on one data spec; the per-dataset entry of the JSON contract."""
    report = SkipReport(echo=echo)
    color = any(m.needs_color for m in methods)
    gray = any(m.needs_gray for m in methods) or not color
    means = {m.name: MeanScores() for m in methods}
    unscored = {m.name: 0 for m in methods}
    total = 0
    started = time.perf_counter()
    bar = progress_bar(manifest_count(spec, split), f"evaluate {Path(spec).name or spec}", "pair", enabled=echo)
    # None: stream 8 samples at a time and let SlotNet.predict_batch size its encoder calls
    # (8 pairs up to 512 px, 1 above: a 1024 px ViT-B batch of 8 would need ~36 GB).
    for batch in _batches(iter_samples(spec, split, color=color, gray=gray, workers=workers, report=report), batch_size or 8):
        total += len(batch)
        bar.update(len(batch))
        for method in methods:
            predictions = method.predict(batch)
            for sample, prediction in zip(batch, predictions, strict=True):
                if prediction is None:
                    unscored[method.name] += 1
                    continue
                scores = mask_scores(prediction, sample.slot_mask)
                means[method.name].add(scores, sample.task)
                if worst is not None and method.name == worst_method:
                    worst.offer(spec, sample, prediction, scores["iou"])
    bar.close()
    seconds = time.perf_counter() - started
    entry: dict[str, Any] = {"n": total, "methods": {}, "notes": [], "skipped": report.to_dict(),
                             "seconds": round(seconds, 3)}
    for method in methods:
        mean = means[method.name]
        if mean.count == 0 and total > 0 and method.needs_objmask:
            entry["notes"].append(f"{method.name}: skipped, the data has no objmask")
            continue
        if mean.count == 0 and total > 0:
            entry["notes"].append(f"{method.name}: no sample could be scored")
            continue
        entry["methods"][method.name] = _summary(mean)
        if unscored[method.name]:
            entry["notes"].append(f"{method.name}: scored on {mean.count} of {total} samples "
                                  f"({unscored[method.name]} have no objmask)")
    if total == 0:
        entry["notes"].append("no sample could be read (all were skipped)")
    expected = manifest_count(spec, split)
    if expected is not None and expected != total:
        entry["notes"].append(f"the manifest lists {expected} {split} samples; {total} were evaluated")
    if echo:
        rate = total / seconds if seconds > 0 else float("inf")
        print(f"{spec}: {total} samples in {seconds:.1f} s ({rate:.1f}/s), {report.count} skipped", file=sys.stderr)
    return entry


def evaluate(
    datasets: Sequence[str],
    checkpoints: Sequence[Any] = (),
    baselines: Sequence[str] | str | None = None,
    split: str = "test",
    batch_size: int | None = None,
    device: str = "auto",
    dtype: str | None = None,
    sam: str | None = None,
    diff_threshold: int = DEFAULT_DIFF_THRESHOLD,
    worst: int = 0,
    sheet: str | Path | None = None,
    sheet_method: str | None = None,
    workers: int = 2,
    echo: bool = False,
    refine: "RefineSettings | None" = None,
) -> dict[str, Any]:
    """Evaluate Slot-Net checkpoints and baselines on each data spec; returns the JSON contract dict.

    ``baselines``: names, a comma list, or None (image-diff, object-mask, and object-box when ``sam``
    is given). ``checkpoints``: folders, loaded :class:`~slotnet.model.SlotNet` models or
    ``(name, model)`` pairs; a folder predicts on the crop it was trained on, refined by ``refine``
    (:class:`slotnet.refine.RefineSettings`, None: slotnet/defaults.yaml's). ``worst``/``sheet``: keep the
    ``worst`` lowest-IoU cases of the sheet method (listed under ``"worst"``) and write them as a contact
    sheet to ``sheet``.
    """
    datasets = [str(d) for d in datasets]
    if not datasets:
        raise UserError("--data: give at least one dataset")
    for spec in datasets:
        if datasets.count(spec) > 1:
            raise UserError(f"--data {spec}: given twice")
        describe_data(spec, split)  # fail fast on a spec that names nothing
    if isinstance(baselines, str) or baselines is None:
        names, notes = parse_baselines(baselines, sam)
    else:
        names, notes = parse_baselines(",".join(baselines) if baselines else "none", sam)
    if batch_size is not None and batch_size < 1:
        raise UserError(f"--batch-size {batch_size}: must be at least 1")
    needs_torch = bool(checkpoints) or "object-box" in names
    resolved_device = str(resolve_device(device)) if needs_torch else "cpu"
    methods: list[Method] = [build_baseline(n, diff_threshold, sam, resolved_device) for n in names]
    methods += load_slotnet_methods(checkpoints, resolved_device, dtype, batch_size, refine)
    if not methods:
        raise UserError("nothing to evaluate: give --checkpoint or --baselines")
    method_names = [m.name for m in methods]
    if sheet_method is None:
        slotnet_rows = [m.name for m in methods if m.name.startswith(SLOTNET_PREFIX)]
        sheet_method = slotnet_rows[0] if slotnet_rows else method_names[0]
    elif sheet_method not in method_names:
        raise UserError(f"--sheet-method {sheet_method}: not evaluated (methods: {', '.join(method_names)})")
    if sheet is not None and worst <= 0:
        worst = 16
    worst_cases = WorstCases(worst, thumbnails=sheet is not None) if worst > 0 else None
    result: dict[str, Any] = {
        "datasets": {},
        "methods": {m.name: {"label": m.label, **m.info} for m in methods},
        "split": split,
        "notes": notes,
    }
    for spec in datasets:
        result["datasets"][spec] = evaluate_dataset(spec, methods, split, batch_size, workers,
                                                    worst_cases, sheet_method, echo)
    if worst_cases is not None:
        result["worst"] = {"method": sheet_method, "cases": [
            {"dataset": c.dataset, "key": c.key, "origin": c.origin, "task": c.task, "iou": 100.0 * c.iou}
            for c in worst_cases.cases()]}
        if sheet is not None:
            rows = worst_cases.rows(sheet_method)
            title = f"worst {len(rows)} cases of {sheet_method} (lowest IoU first)"
            write_sheet(sheet, rows, title)
            result["worst"]["sheet"] = str(sheet)
    return result


# ---------------------------------------------------------------------------------------------- output


def _cell(entry: dict[str, Any] | None, metric: str) -> str:
    if entry is None or entry.get(metric) is None:
        return "-"
    return f"{entry[metric]:.2f}"


def format_table(result: dict[str, Any]) -> str:
    """The paper-style markdown table: rows are methods, columns F1 and IoU per dataset (in %)."""
    datasets = result["datasets"]
    header = ["Method"]
    for spec, entry in datasets.items():
        header += [f"{spec} (n={entry['n']}) F1", "IoU"]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    for name, info in result["methods"].items():
        cells = [info.get("label", name)]
        for entry in datasets.values():
            method = entry["methods"].get(name)
            cells += [_cell(method, "f1"), _cell(method, "iou")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_task_tables(result: dict[str, Any]) -> str:
    """Per-task breakdown (F1 / IoU per method) for each dataset whose samples carry a task."""
    parts = []
    names = list(result["methods"])
    for spec, entry in result["datasets"].items():
        tasks: dict[str, int] = {}
        for method in entry["methods"].values():
            for task, scores in method.get("per_task", {}).items():
                tasks[task] = max(tasks.get(task, 0), int(scores["n"]))
        if not tasks:
            continue
        header = ["Task", "n"] + [f"{name} F1 / IoU" for name in names]
        lines = [f"Per task: {spec}", "", "| " + " | ".join(header) + " |",
                 "|" + "|".join(["---", "---:"] + ["---:"] * len(names)) + "|"]
        for task, count in sorted(tasks.items()):
            cells = [task, str(count)]
            for name in names:
                scores = entry["methods"].get(name, {}).get("per_task", {}).get(task)
                cells.append(f"{_cell(scores, 'f1')} / {_cell(scores, 'iou')}" if scores else "-")
            lines.append("| " + " | ".join(cells) + " |")
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


def format_notes(result: dict[str, Any]) -> str:
    lines = [f"note: {n}" for n in result.get("notes", [])]
    for spec, entry in result["datasets"].items():
        lines += [f"note: {spec}: {n}" for n in entry.get("notes", [])]
        if entry["skipped"]["count"]:
            lines.append(f"note: {spec}: {entry['skipped']['count']} bad samples skipped "
                         f"(listed in the JSON under skipped), first: {entry['skipped']['samples'][0]}")
    if "worst" in result:
        lines.append(f"note: worst cases are those of {result['worst']['method']}"
                     + (f", sheet {result['worst']['sheet']}" if "sheet" in result["worst"] else ""))
    return "\n".join(lines)


def format_markdown(result: dict[str, Any]) -> str:
    """Table, per-task tables and notes as one markdown document."""
    parts = ["## Slot segmentation (mean over images, %)", "", format_table(result)]
    tasks = format_task_tables(result)
    if tasks:
        parts += ["", tasks]
    notes = format_notes(result)
    if notes:
        parts += ["", "\n".join(f"- {line[len('note: '):]}" for line in notes.splitlines())]
    return "\n".join(parts) + "\n"


def write_json(path: str | Path, result: dict[str, Any]) -> None:
    """Write ``result`` as strict JSON (no NaN), atomically (missing parent folders are created)."""
    atomic_write_json(path, result, indent=2, allow_nan=False)
