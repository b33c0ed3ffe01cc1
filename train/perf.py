"""Training-speed settings chosen once at start-up: threads, mixed precision, optimizer kernels.

The training loop calls one line::

    perf = configure_training(cfg, use_cpu)   # then Accelerator(mixed_precision=perf.mixed_precision, ...)
                                              # and AdamW(..., **perf.optimizer_kwargs)

and ``benchmarks/train_throughput.py`` uses the same function, so the benchmark measures what a run does.

* ``train.threads``: ``torch.set_num_threads`` (and one inter-op thread: a training step has no
  independent ops to overlap, and an idle inter-op pool only competes with the loader workers).
* ``train.mixed_precision``: ``auto`` is bf16 on a GPU; on a CPU it is bf16 only where the CPU has
  native bf16 (AVX512-BF16 or AMX-BF16, read from the CPU flags at start-up), else fp32. An explicit
  ``bf16`` on a CPU without native bf16 falls back to fp32 with a warning: there bf16 autocast is
  about 6x slower than fp32 (measured on an AVX2-only EPYC, 13 vs 79 GFLOP/s).
* AdamW with the fused kernel (``fused=True``) on CPU: one kernel for all parameters instead of about
  ten small ops per parameter tensor (the tiny model has 163 of them).
"""
from __future__ import annotations

import functools
import logging
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import torch

from slotnet.errors import UserError

log = logging.getLogger("train")

# /proc/cpuinfo flags that mean the CPU computes bf16 dot products natively.
NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")


@functools.lru_cache(maxsize=1)
def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags (Linux ``/proc/cpuinfo``); empty where unknown (then nothing is assumed)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith(("flags", "Features")):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def cpu_has_native_bf16() -> bool:
    """True when the CPU has AVX512-BF16 or AMX-BF16 (x86 only; elsewhere False: never assumed)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    return any(flag in cpu_flags() for flag in NATIVE_BF16_FLAGS)


MIXED_PRECISION_CHOICES = ("auto", "no", "bf16", "fp16")


def resolve_mixed_precision(requested: str, use_cpu: bool) -> tuple[str, str | None]:
    """``train.mixed_precision`` -> (what to run: no | bf16 | fp16, a warning or None).

    :class:`UserError` for a value outside auto | no | bf16 | fp16.
    """
    if requested not in MIXED_PRECISION_CHOICES:
        raise UserError(f"train.mixed_precision must be auto, no, bf16 or fp16, got {requested!r}")
    if not use_cpu:
        return ("bf16" if requested == "auto" else requested), None
    native = cpu_has_native_bf16()
    if requested == "auto":
        return ("bf16" if native else "no"), None
    if requested == "bf16" and not native:
        return "no", ("train.mixed_precision=bf16 but this CPU has no native bf16 (AVX512-BF16/AMX): "
                      "running fp32, bf16 autocast would be several times slower here")
    if requested == "fp16":
        return "no", "train.mixed_precision=fp16 on a CPU: running fp32 (fp16 matmuls on CPU run at ~0.4 GFLOP/s)"
    return requested, None


@dataclass
class TrainPerf:
    """What :func:`configure_training` chose (logged once, and passed on by the loop)."""

    mixed_precision: str
    threads: int
    optimizer_kwargs: dict[str, Any] = field(default_factory=dict)
    native_bf16: bool = False
    notes: list[str] = field(default_factory=list)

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

    ``cfg`` is the training config (``train.threads``, ``train.mixed_precision``). Raises nothing for a
    CPU without native bf16: it falls back to fp32 and says so in the log.
    """
    tcfg = cfg["train"]
    threads = tcfg.get("threads")
    if threads:
        torch.set_num_threads(int(threads))
        _set_interop_threads(1)
    mixed_precision, warning = resolve_mixed_precision(str(tcfg.get("mixed_precision", "auto")), use_cpu)
    notes = [warning] if warning else []
    if warning:
        log.warning(warning)
    optimizer_kwargs: dict[str, Any] = {}
    if use_cpu:
        optimizer_kwargs["fused"] = True  # torch >= 2.4 has a fused CPU AdamW (same update, one kernel)
    perf = TrainPerf(mixed_precision=mixed_precision, threads=torch.get_num_threads(),
                     optimizer_kwargs=optimizer_kwargs, native_bf16=cpu_has_native_bf16(), notes=notes)
    log.info("speed settings: %s", perf.describe())
    return perf
