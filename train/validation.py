"""Validation during training: exactly what ``slotnet evaluate`` computes, on the val split.

The same reader (:mod:`slotnet.datasets`: the original images at their own resolution, every data
spec evaluation accepts), the same predict path (:class:`slotnet.evaluate.SlotNetMethod`, i.e.
:meth:`SlotNet.predict_batch`: SAM resize and letterbox, logits upscaled to the original (H, W),
threshold at 0, in fp32), in groups of :data:`EVAL_GROUP` samples as ``evaluate_dataset`` streams
them, and the same metric (:func:`slotnet.metrics.mask_scores`, mean over images). Nothing of the
training loader (its resize, augmentation or batching) is involved, so the validation IoU of a
checkpoint equals ``slotnet evaluate --split val`` of that checkpoint.

With several processes, sample ``i`` of the split is scored by rank ``i % world_size`` and the
per-image score sums are added across ranks, so the figure does not depend on the process count.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Iterator

import torch

from slotnet.datasets import EvalSample, RawSample, SkipReport, decode_sample, describe_data, iter_raw_samples
from slotnet.errors import SampleError, UserError
from slotnet.metrics import METRIC_NAMES, MeanScores, mask_scores
from slotnet.shardio import is_manifest_folder, manifest_count, resolve_shards

if TYPE_CHECKING:
    from slotnet.model import SlotNet

# Samples per predict call: what evaluate_dataset streams when --batch-size is not given (predict_batch
# then sizes its own encoder calls). The same grouping gives the same batched arithmetic.
EVAL_GROUP = 8


@dataclass(frozen=True)
class ValidationData:
    """The val split to score: data specs as ``slotnet evaluate --data`` takes them, a split, a cap.

    ``max_samples``: score only the first N samples of the split (all ranks together); None = all.
    ``expected``: the manifest's sample count of the split when known (for the log line).
    ``framing``: ``data.framing``; ``change`` predicts on the crop around the change (``slotnet.framing``).
    """

    specs: tuple[str, ...]
    split: str
    max_samples: int | None = None
    expected: int | None = None
    framing: str = "none"

    def raw_samples(self, report: SkipReport) -> Iterator[RawSample]:
        """Encoded samples of every spec in evaluation's order, capped at ``max_samples``."""
        chained = itertools.chain.from_iterable(iter_raw_samples(spec, self.split, report) for spec in self.specs)
        return itertools.islice(chained, self.max_samples)


def resolve_validation_data(spec: Any, split: str, max_samples: int | None,
                            framing: str = "none") -> tuple[ValidationData | None, str]:
    """``data.val`` -> (ValidationData, "") or (None, why there is no validation).

    A datagen folder whose manifest lists no ``split`` samples counts as empty (validation skipped);
    a spec that names nothing readable is a :class:`UserError` naming ``data.val``.
    """
    if spec in (None, "", []):
        return None, "data.val is not set"
    if max_samples is not None and int(max_samples) < 1:
        raise UserError(f"data.val_max_samples must be >= 1 or null, got {max_samples}")
    specs = [str(s) for s in spec] if isinstance(spec, (list, tuple)) else [str(spec)]
    kept: list[str] = []
    expected: int | None = 0
    for item in specs:
        count = manifest_count(item, split)  # None: not a datagen folder, or its shards have no counts
        if count == 0 or (count is None and is_manifest_folder(item) and not resolve_shards(item, split)):
            continue  # a datagen folder without this split
        try:
            describe_data(item, split)
        except UserError as err:
            raise UserError(f"data.val: {err}") from None
        kept.append(item)
        expected = None if count is None or expected is None else expected + count
    if not kept:
        return None, f"data.val {spec} has an empty {split} split"
    cap = None if max_samples is None else int(max_samples)
    return ValidationData(tuple(kept), split, cap, expected, framing), ""


def _decoded(raws: Iterator[RawSample], report: SkipReport) -> Iterator[EvalSample]:
    """Decode like ``slotnet evaluate`` (RGB, the foundation decoder); bad samples are counted, not fatal."""
    for raw in raws:
        try:
            yield decode_sample(raw, color=True, gray=False)
        except SampleError as err:
            report.add(str(err))


def _groups(samples: Iterator[EvalSample], size: int) -> Iterator[list[EvalSample]]:
    while True:
        group = list(itertools.islice(samples, size))
        if not group:
            return
        yield group


def score_rank(model: "SlotNet", data: ValidationData, rank: int = 0, world_size: int = 1) -> torch.Tensor:
    """This rank's share of the split -> float64 (len(METRIC_NAMES) + 2,): per-image score sums, images, skipped.

    The sums are of scores in [0, 1] in :data:`slotnet.metrics.METRIC_NAMES` order; adding the
    tensors of all ranks gives the sums over the whole split.
    """
    from slotnet.evaluate import SlotNetMethod
    from slotnet.framing import FramedSlotNet

    # framed and refined as slotnet evaluate frames and refines the saved checkpoint (slotnet/defaults.yaml's refine)
    method = SlotNetMethod(FramedSlotNet(model, data.framing), "slotnet:validation")
    report = SkipReport()
    mine = itertools.islice(data.raw_samples(report), rank, None, world_size)
    mean = MeanScores()
    for group in _groups(_decoded(mine, report), EVAL_GROUP):
        for sample, prediction in zip(group, method.predict(group), strict=True):
            mean.add(mask_scores(prediction, sample.slot_mask))
    sums = [float(mean.sums[name]) for name in METRIC_NAMES]
    return torch.tensor([*sums, float(mean.count), float(report.count)], dtype=torch.float64)


def validate(model: "SlotNet", data: ValidationData, rank: int = 0, world_size: int = 1,
             reduce_sum: Callable[[torch.Tensor], torch.Tensor] | None = None) -> dict[str, Any]:
    """Mean IoU / F1 / precision / recall (%) of ``model`` over the whole split, as ``slotnet evaluate`` gives them.

    Returns ``{"n": images scored, "skipped": bad samples, "iou": .., "f1": .., "precision": .., "recall": ..}``
    (NaN scores when ``n`` is 0). ``reduce_sum`` adds a tensor over all ranks (e.g.
    ``lambda t: accelerator.reduce(t.to(device), "sum").cpu()``); it is needed when ``world_size > 1``.
    Every rank must call this (the reduction is a collective).
    """
    if world_size > 1 and reduce_sum is None:
        raise ValueError("validate with world_size > 1 needs reduce_sum")
    sums = score_rank(model, data, rank, world_size)
    if reduce_sum is not None:
        sums = reduce_sum(sums).to(torch.float64)
    count = int(sums[len(METRIC_NAMES)])
    out: dict[str, Any] = {"n": count, "skipped": int(sums[len(METRIC_NAMES) + 1])}
    for index, name in enumerate(METRIC_NAMES):
        out[name] = 100.0 * float(sums[index]) / count if count else float("nan")
    return out


def describe(data: ValidationData) -> str:
    """One phrase for the log: what is validated."""
    where = ", ".join(data.specs) + ("" if data.framing == "none" else f" (data.framing={data.framing})")
    if data.max_samples is not None and (data.expected is None or data.expected > data.max_samples):
        return f"the first {data.max_samples} {data.split} samples of {where} (data.val_max_samples)"
    return f"every {data.split} sample of {where}"


def scores_line(scores: dict[str, Any]) -> str:
    return f"IoU {scores['iou']:.2f} F1 {scores['f1']:.2f} over {scores['n']} images"

