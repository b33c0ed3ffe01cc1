"""Training-speed settings chosen once at start-up: threads and the optimizer kernel.

The training loop sets the threads in one line (``train/setup.py:setup_run``)::

    perf = configure_training(cfg, use_cpu)      # then AdamW(..., **perf.optimizer_kwargs) in make_optimizer

and ``benchmarks/train_throughput.py`` uses the same function, so the benchmark measures what a run does.

* ``train.threads``: ``torch.set_num_threads`` and one inter-op thread (a training step has no
  independent ops to overlap; an idle inter-op pool only competes with the loader workers).
* AdamW with the fused kernel (``fused=True``) on CPU: one kernel for all parameters instead of about
  ten small ops per parameter tensor (the tiny model has 163 of them).
* Mixed precision is not chosen here: ``slotnet.devices.resolve_dtype`` is the one rule (``auto``
  picks bf16 on a CPU only where it is native, AVX512-BF16 or AMX, detected at start-up; an explicit
  bf16 elsewhere is emulated, with a warning; never fp16 on CPU). This
  module only reports whether the CPU has native bf16, so the log says when ``train.mixed_precision=bf16``
  is available (1.1-1.25x the fp32 samples/s of the tiny step on such a CPU, measured).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Mapping

import torch

from slotnet.devices import cpu_has_native_bf16

log = logging.getLogger("train")


@dataclass
class TrainPerf:
    """What :func:`configure_training` chose (logged once, and passed on by the loop)."""

    threads: int
    optimizer_kwargs: dict[str, Any] = field(default_factory=dict)
    native_bf16: bool = False

    def describe(self) -> str:
        kernel = "fused" if self.optimizer_kwargs.get("fused") else "default"
        return (f"{self.threads} compute thread(s), AdamW kernel {kernel}, "
                f"CPU native bf16 {'yes (train.mixed_precision=bf16 is available)' if self.native_bf16 else 'no'}")


def _set_interop_threads(count: int) -> None:
    try:
        torch.set_num_interop_threads(count)
    except RuntimeError:  # only settable before the first inter-op work; then leave it as it is
        pass


def configure_training(cfg: Mapping[str, Any], use_cpu: bool) -> TrainPerf:
    """Apply ``train.threads`` and choose the optimizer kernel (see module doc); ``cfg`` is the training config."""
    tcfg = cfg["train"]
    threads = tcfg.get("threads")
    if threads:
        torch.set_num_threads(int(threads))
        _set_interop_threads(1)
    optimizer_kwargs: dict[str, Any] = {}
    if use_cpu:
        optimizer_kwargs["fused"] = True  # torch >= 2.4 has a fused CPU AdamW (same update, one kernel)
    perf = TrainPerf(threads=torch.get_num_threads(),
                     optimizer_kwargs=optimizer_kwargs, native_bf16=cpu_has_native_bf16())
    log.info("speed settings: %s", perf.describe())
    return perf
