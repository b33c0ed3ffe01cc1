"""The optional transformers models of slerp: references resolved by :mod:`slotnet.hub`.

A model key (``slots.model``, ``depth.model``, ``reid.model``, ``matching.*_model``) is a local
folder or a hub id ``org/name[@revision]``. Under ``auto`` a learned backend is available only
when its weights are local; a backend named explicitly may download them.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from slotnet import hub


def local_model_dir(value: Any, key: str, context: Mapping[str, Any] | None = None) -> tuple[bool, str]:
    """``available()`` of a learned backend: (ok, reason) for the model reference ``value`` of ``key``."""
    ok, reason = hub.check_refs({key: value}, context)
    if not ok:
        return ok, reason
    cached, _ = hub.resolve_cached(value)
    if cached is not None and Path(cached).is_dir() and not (Path(cached) / "config.json").is_file():
        return False, f"{key}={value} is not a transformers model folder (no config.json)"
    return ok, reason


def model_path(value: Any, key: str) -> str:
    """The local folder of the model reference ``value`` of ``key`` (downloaded when it is a hub id not yet cached)."""
    return hub.resolve(value, key)


def torch_device(cfg: Any) -> Any:
    from slotnet.devices import resolve_device

    return resolve_device(str(cfg.device), option="device")
