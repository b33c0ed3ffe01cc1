"""The one device and dtype parser of every command (``--device``, ``device=``, ``--dtype``, ``dtype=``).

    device = resolve_device("auto")            # cuda:LOCAL_RANK when CUDA is there, else cpu
    dtype = resolve_dtype("auto", device)      # bf16 on a bf16 GPU / native-bf16 CPU, else fp16 GPU / fp32 CPU

Names (case-insensitive):

* devices: ``auto``, ``cpu``, ``cuda`` (= ``cuda:LOCAL_RANK``, the process's own GPU under
  ``accelerate launch`` / ``torchrun``), ``cuda:N``, ``mps``;
* dtypes: ``auto``, ``fp32``/``float32``, ``bf16``/``bfloat16``, ``fp16``/``float16``/``half``.

On CPU, ``auto`` picks bf16 only when the CPU computes it natively (AVX512-BF16 or AMX). Elsewhere
bf16 is emulated and 10-500x slower than fp32, so ``auto`` picks fp32 there; an explicit bf16 still
runs (results agree with native bf16, only slower), with one warning line per process on stderr.
fp16 on CPU is always refused.

torch is imported inside the functions, so importing this module stays cheap for CLIs.
"""
from __future__ import annotations

import functools
import os
import sys
from typing import TYPE_CHECKING

from slotnet.errors import UserError

if TYPE_CHECKING:
    import torch

DEVICE_NAMES = "auto, cpu, cuda, cuda:N or mps"
DTYPE_NAMES = "auto, fp32 (no), bf16 or fp16"
_DTYPE_ALIASES = {
    "fp32": "fp32", "float32": "fp32", "float": "fp32", "no": "fp32",
    "bf16": "bf16", "bfloat16": "bf16",
    "fp16": "fp16", "float16": "fp16", "half": "fp16",
}
# /proc/cpuinfo flags of CPUs with bf16 arithmetic in hardware.
NATIVE_BF16_FLAGS = frozenset({"avx512_bf16", "amx_bf16"})
# What asked for emulated bf16 first in this process (the warning is printed once).
_emulated_bf16_warned: list[str] = []


def local_rank() -> int:
    """This process's rank on its machine (accelerate/torchrun set ``LOCAL_RANK``), 0 otherwise."""
    try:
        return int(os.environ.get("LOCAL_RANK", "0"))
    except ValueError:
        return 0


def resolve_device(name: str | None = "auto", *, option: str = "--device") -> "torch.device":
    """A device name -> ``torch.device``; :class:`UserError` naming ``option`` for an unknown or absent device."""
    import torch

    text = str(name or "auto").strip().lower()
    if text == "auto":
        text = "cuda" if torch.cuda.is_available() else "cpu"
    if text == "cpu":
        return torch.device("cpu")
    if text == "mps":
        mps = getattr(torch.backends, "mps", None)
        if mps is None or not mps.is_available():
            raise UserError(f"{option} mps: the MPS backend is not available on this machine")
        return torch.device("mps")
    if text == "cuda" or text.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise UserError(f"{option} {name}: CUDA is not available on this machine (use auto or cpu)")
        count = max(1, torch.cuda.device_count())
        if text == "cuda":
            return torch.device("cuda", local_rank() % count)
        index_text = text.partition(":")[2]
        if not index_text.isdigit():
            raise UserError(f"{option} {name!r} is unknown (use {DEVICE_NAMES})")
        if int(index_text) >= count:
            raise UserError(f"{option} {name}: this machine has {count} CUDA device(s)")
        return torch.device("cuda", int(index_text))
    raise UserError(f"{option} {name!r} is unknown (use {DEVICE_NAMES})")


def cpu_flags(cpuinfo: str = "/proc/cpuinfo") -> frozenset[str]:
    """The feature flags of the first CPU in ``/proc/cpuinfo`` (empty where there is no such file)."""
    try:
        with open(cpuinfo, encoding="ascii", errors="replace") as handle:
            for line in handle:
                if line.startswith("flags"):
                    return frozenset(line.partition(":")[2].split())
    except OSError:
        pass
    return frozenset()


def cpu_has_native_bf16(capability: str | None = None, flags: frozenset[str] | None = None) -> bool:
    """True when the CPU computes bf16 in hardware (AVX512-BF16 or AMX) and torch uses AVX-512 kernels.

    ``capability`` is ``torch.backends.cpu.get_cpu_capability()`` (``DEFAULT``, ``AVX2``,
    ``AVX512``, ...), ``flags`` the ``/proc/cpuinfo`` flags; both are read from this machine when
    not given. Where there is no ``/proc/cpuinfo``, torch's own probe decides.
    """
    if capability is None and flags is None:
        return _this_cpu_has_native_bf16()
    if capability is None:
        import torch

        capability = torch.backends.cpu.get_cpu_capability()
    flags = cpu_flags() if flags is None else flags
    if not str(capability).upper().startswith(("AVX512", "AMX")):
        return False  # torch's bf16 kernels need its AVX-512 code path
    return bool(flags & NATIVE_BF16_FLAGS)


@functools.lru_cache(maxsize=1)
def _this_cpu_has_native_bf16() -> bool:
    import torch

    capability = torch.backends.cpu.get_cpu_capability()
    flags = cpu_flags()
    if flags:
        return cpu_has_native_bf16(capability, flags)
    probe = getattr(torch.cpu, "_is_avx512_bf16_supported", None)  # no /proc/cpuinfo (not Linux)
    return bool(str(capability).upper().startswith(("AVX512", "AMX")) and probe is not None and probe())


def resolve_dtype(name: str | None, device: "torch.device | str", *, option: str = "--dtype") -> "torch.dtype":
    """A dtype name for ``device`` -> ``torch.dtype`` (always a dtype: ``torch.float32`` means full precision).

    ``auto``: bf16 on a CUDA GPU with bf16, fp16 on an older GPU, bf16 on a CPU with native bf16,
    fp32 on any other CPU. An explicit bf16 on a CPU without native bf16 runs emulated, with one
    warning line (:func:`warn_emulated_bf16`); fp16 on CPU is a :class:`UserError` naming ``option``.
    """
    import torch

    device_type = torch.device(device).type if not isinstance(device, torch.device) else device.type
    text = str(name or "auto").strip().lower()
    if text == "auto":
        if device_type == "cuda":
            return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
        if device_type == "cpu" and cpu_has_native_bf16():
            return torch.bfloat16
        return torch.float32
    if text not in _DTYPE_ALIASES:
        raise UserError(f"{option} {name!r} is unknown (use {DTYPE_NAMES})")
    kind = _DTYPE_ALIASES[text]
    if kind == "fp32":
        return torch.float32
    if device_type == "cpu":
        if kind == "fp16":
            raise UserError(f"{option} {name}: fp16 on CPU is emulated and hundreds of times slower; use fp32 or auto")
        if not cpu_has_native_bf16():
            warn_emulated_bf16(f"{option} {name}")
    return torch.bfloat16 if kind == "bf16" else torch.float16


def warn_emulated_bf16(what: str) -> None:
    """Say once per process that bf16 on this CPU is emulated (no AVX512-BF16/AMX) and slower than fp32."""
    if _emulated_bf16_warned:
        return
    _emulated_bf16_warned.append(what)
    print(f"warning: {what}: this CPU has no native bf16 (AVX512-BF16 or AMX); bf16 is emulated and "
          "slower than fp32 here (auto picks fp32)", file=sys.stderr, flush=True)


def autocast_dtype(dtype: "torch.dtype") -> "torch.dtype | None":
    """The dtype to autocast to, or None for plain fp32 (the convention of ``SlotNet.predict``)."""
    import torch

    return None if dtype == torch.float32 else dtype


def mixed_precision_name(dtype: "torch.dtype") -> str:
    """accelerate's ``mixed_precision`` for a resolved dtype: ``no``, ``bf16`` or ``fp16``."""
    import torch

    return {torch.float32: "no", torch.bfloat16: "bf16", torch.float16: "fp16"}[dtype]


def dtype_name(dtype: "torch.dtype | None") -> str:
    """``torch.bfloat16`` -> ``bf16`` (None and float32 -> ``fp32``), for logs and result files."""
    import torch

    if dtype is None:
        return "fp32"
    return {torch.float32: "fp32", torch.bfloat16: "bf16", torch.float16: "fp16"}.get(dtype, str(dtype))
