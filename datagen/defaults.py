"""datagen/defaults.yaml, the one place datagen's defaults live, and a section of a config over it."""
from __future__ import annotations

import copy
import functools
from pathlib import Path
from typing import Any, Mapping

from slotnet.config import read_yaml

DEFAULTS_YAML = Path(__file__).resolve().with_name("defaults.yaml")


@functools.lru_cache(maxsize=1)
def _defaults() -> dict[str, Any]:
    return read_yaml(DEFAULTS_YAML)


def _merged(base: Mapping[str, Any], given: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(dict(base))
    for key, value in given.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def config_section(cfg: Mapping[str, Any] | None, name: str) -> dict[str, Any]:
    """Section ``name`` of the datagen config ``cfg`` over the same section of the defaults file.

    A full config (from ``load_config``) comes back as it is; a backend built from a partial config
    (a test, a benchmark, ``None``) gets the defaults for what it leaves out."""
    given = cfg.get(name) if isinstance(cfg, Mapping) else None
    return _merged(_defaults()[name], given if isinstance(given, Mapping) else {})
