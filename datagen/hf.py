"""Shared helpers of the generative backends: dtype/device, loading, generators.

Model references (a local path or a hub id ``org/name[@revision]``) are resolved by
:mod:`slotnet.hub`: ``available()`` calls ``hub.check_refs(keys, context)`` (under ``auto`` the
weights must be local; a named backend may download), ``__init__`` calls ``hub.resolve`` and loads
the returned local folder, so ``from_pretrained`` here never touches the network.

Under ``accelerate launch`` / ``torchrun`` each process uses its own GPU, ``cuda:$LOCAL_RANK``.
Pipelines are loaded once per process (:func:`cached_load`) and shared between stages that use
the same weights (removal.model and outpaint.refine_model are often the same folder).
"""
from __future__ import annotations

import importlib
import threading
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

# local_rank and derive_seed are re-exported for the stages (one rank and one seed helper in the project).
from slotnet.devices import local_rank as local_rank
from slotnet.devices import resolve_device, resolve_dtype
from slotnet.seeding import derive_seed as derive_seed

if TYPE_CHECKING:
    import PIL.Image
    import torch

_CACHE: dict[tuple, Any] = {}
_CACHE_LOCK = threading.Lock()


def missing_packages(*names: str) -> str | None:
    """``None`` when every package is importable, else a reason; cheap (find_spec, no import)."""
    import importlib.util

    missing = [n for n in names if importlib.util.find_spec(n) is None]
    return f"not installed: {', '.join(missing)}" if missing else None


def select_device(requested: str = "auto") -> str:
    """``device=`` of a datagen stage -> a device string (``cpu``, ``cuda:LOCAL_RANK``, ``cuda:N``); see :mod:`slotnet.devices`."""
    return str(resolve_device(requested, option="device"))


def select_dtype(requested: str, device: str) -> "torch.dtype":
    """``dtype=`` of a datagen stage for ``device``: :func:`slotnet.devices.resolve_dtype` (no fp16 on CPU;
    bf16 there is emulated, with a warning, unless the CPU has it natively)."""
    return resolve_dtype(requested, device, option="dtype")


def dtype_kwargs(dtype: Any) -> dict[str, Any]:
    """The dtype keyword of ``from_pretrained``: diffusers >= 0.36 renamed ``torch_dtype`` to ``dtype``."""
    try:
        renamed = hasattr(importlib.import_module("diffusers.utils.deprecation_utils"), "_resolve_dtype")
    except ImportError:
        renamed = False
    return {"dtype": dtype} if renamed else {"torch_dtype": dtype}


def from_pretrained(cls: Any, path: str, **kwargs: Any) -> Any:
    """``cls.from_pretrained(path, local_files_only=True)``, retrying with ``variant="fp16"``.

    Some public repos (e.g. destitech/controlnet-inpaint-dreamer-sdxl) ship only ``*.fp16.safetensors``;
    a folder downloaded with ``--include "*.fp16.*"`` looks the same.
    """
    try:
        return cls.from_pretrained(path, local_files_only=True, **kwargs)
    except (OSError, ValueError) as first:
        if "variant" in kwargs:
            raise
        try:
            return cls.from_pretrained(path, local_files_only=True, variant="fp16", **kwargs)
        except (OSError, ValueError):
            raise first from None


def check_finite(images: np.ndarray, where: str) -> None:
    """A diffusers float output with NaNs is a SampleError with the usual fix (fp16 SDXL VAE)."""
    if not np.isfinite(images).all():
        from slotnet.errors import SampleError

        raise SampleError(f"{where}: the pipeline returned NaNs (the SDXL VAE overflows in fp16: set the *.vae key to "
                          "madebyollin/sdxl-vae-fp16-fix, or dtype=bf16/fp32)")


def cpu_generator(seed: int) -> "torch.Generator":
    """A fresh CPU generator for one work unit: the same seed gives the same noise on any device."""
    import torch

    return torch.Generator("cpu").manual_seed(int(seed) % (2**63))


def cached_load(key: tuple, loader: Callable[[], Any]) -> Any:
    """Load once per process: stages asking for the same (class, path, dtype, device) share it."""
    with _CACHE_LOCK:
        if key not in _CACHE:
            _CACHE[key] = loader()
        return _CACHE[key]


def clear_cache() -> None:
    """Drop the loaded pipelines (tests, or freeing GPU memory between builds)."""
    with _CACHE_LOCK:
        _CACHE.clear()


def quiet_diffusers() -> None:
    """No per-call progress bars or info logs from diffusers/transformers in batch jobs."""
    try:
        from diffusers.utils import logging as dlogging

        dlogging.set_verbosity_error()
        dlogging.disable_progress_bar()
    except Exception:  # cosmetic only: an old or partial diffusers must not stop a build
        pass
    try:
        from transformers.utils import logging as tlogging

        tlogging.set_verbosity_error()
        tlogging.disable_progress_bar()
    except Exception:  # cosmetic only, as above
        pass


def to_pil(image: np.ndarray) -> "PIL.Image.Image":
    """RGB uint8 (H, W, 3) or gray uint8 (H, W) -> PIL image."""
    from PIL import Image

    return Image.fromarray(np.ascontiguousarray(image))


def np_output_to_uint8(images: np.ndarray) -> np.ndarray:
    """A diffusers ``output_type="np"`` batch, float (B, H, W, 3) in [0, 1] -> uint8 (B, H, W, 3)."""
    return (np.clip(np.nan_to_num(images, nan=0.5), 0.0, 1.0) * 255.0).round().astype(np.uint8)


def multiple_of(value: float, base: int = 8) -> int:
    """Nearest multiple of ``base`` (at least ``base``)."""
    return max(base, int(round(value / base)) * base)
