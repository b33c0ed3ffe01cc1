"""Loading the optional transformers models of slerp from local folders (no downloads)."""
from __future__ import annotations

from pathlib import Path
from typing import Any


def local_model_dir(value: Any, key: str) -> tuple[bool, str]:
    """(ok, reason): ``value`` must be a local folder with a config.json (weights are never downloaded here)."""
    if not value:
        return False, f"{key} is not set"
    path = Path(str(value))
    if not (path / "config.json").is_file():
        return False, f"{key}={value} is not a local model folder with config.json"
    return True, f"{key}={value}"


def torch_device(cfg: Any) -> Any:
    from slotnet.devices import resolve_device

    return resolve_device(str(cfg.device), option="device")
