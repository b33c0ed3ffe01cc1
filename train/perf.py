"""Training-speed settings chosen once at start-up: threads, mixed precision, optimizer kernels.

The training loop calls one line::

    perf = configure_training(cfg, use_cpu)   # then Accelerator(mixed_precision=perf.mixed_precision, ...)
                                              # and AdamW(..., **perf.optimizer_kwargs)

and ``benchmarks/train_throughput.py`` uses the same function, so the benchmark measures what a run does.

* ``train.threads``: ``torch.set_num_threads`` (and one inter-op thread: a training step has no
  independent ops to overlap, and an idle inter-op pool only competes with the loader workers).
* ``train.mixed_precision``: resolved by :func:`slotnet.devices.resolve_dtype` (the project's one
  dtype rule): ``auto`` is bf16 on a GPU and, on a CPU, bf16 only where the CPU has native bf16
  (AVX512-BF16 or AMX, detected at start-up), else fp32; an explicit ``bf16`` on a CPU without
  native bf16, or ``fp16`` on a CPU, is a one-line error (there bf16 autocast is about 6x slower
  than fp32: 13 vs 79 GFLOP/s measured on an AVX2-only EPYC).
* AdamW with the fused kernel (``fused=True``) on CPU: one kernel for all parameters instead of about
  ten small ops per parameter tensor (the tiny model has 163 of them).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Mapping

import torch

from slotnet.devices import cpu_has_native_bf16, mixed_precision_name, resolve_dtype
from slotnet.errors import UserError

log = logging.getLogger("train")

MIXED_PRECISION_CHOICES = ("auto", "no", "bf16", "fp16")


def resolve_mixed_precision(requested: str, use_cpu: bool) -> str:
    """``train.mixed_precision`` -> accelerate's ``no`` | ``bf16`` | ``fp16`` (:class:`UserError` if not allowed here)."""
    if requested not in MIXED_PRECISION_CHOICES:
        raise UserError(f"train.mixed_precision must be auto, no, bf16 or fp16, got {requested!r}")
    if not use_cpu and torch.cuda.is_available():
        return "bf16" if requested == "auto" else requested
    return mixed_precision_name(resolve_dtype(requested, "cpu", option="train.mixed_precision"))


@dataclass
class TrainPerf:
    """What :func:`configure_training` chose (logged once, and passed on by the loop)."""

    mixed_precision: str
    threads: int
    optimizer_kwargs: dict[str, Any] = field(default_factory=dict)
    native_bf16: bool = False

    def describe(self) -> str:
        kernel = "fused" if self.optimizer_kwargs.get("fused") else "default"
        return (f"{self.threads} compute thread(s), mixed precision {self.mixed_precision} "
                f"(CPU native bf16: {'yes' if self.native_bf16 else 'no'}), AdamW kernel {kernel}")


def _set_interop_threads(count: int) -> None:
    try:
        torch.set_num_interop_threads(count)
    except RuntimeError:  # only settable before the first inter-op work; then leave it as it is
        pass


def configure_training(cfg: Mapping[str, Any], use_cpu: bool) -> TrainPerf:
    """Apply the thread settings and choose mixed precision and the optimizer kernel (see module doc).

    ``cfg`` is the training config (``train.threads``, ``train.mixed_precision``). :class:`UserError`
    for bf16 on a CPU without native bf16 or fp16 on a CPU (see :func:`slotnet.devices.resolve_dtype`).
    """
    tcfg = cfg["train"]
    threads = tcfg.get("threads")
    if threads:
        torch.set_num_threads(int(threads))
        _set_interop_threads(1)
    mixed_precision = resolve_mixed_precision(str(tcfg.get("mixed_precision", "auto")), use_cpu)
    optimizer_kwargs: dict[str, Any] = {}
    if use_cpu:
        optimizer_kwargs["fused"] = True  # torch >= 2.4 has a fused CPU AdamW (same update, one kernel)
    perf = TrainPerf(mixed_precision=mixed_precision, threads=torch.get_num_threads(),
                     optimizer_kwargs=optimizer_kwargs, native_bf16=cpu_has_native_bf16())
    log.info("speed settings: %s", perf.describe())
    return perf
