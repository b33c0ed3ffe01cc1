"""Configs for tests: the package defaults plus dotted overrides."""
from __future__ import annotations

from slotnet.config import Config, load_config
from tests.helpers.paths import DATAGEN_DEFAULTS


def datagen_config(*overrides: str) -> Config:
    """``datagen/defaults.yaml`` with ``overrides`` (``"canvas.size=128"``, ...)."""
    return load_config(DATAGEN_DEFAULTS, None, list(overrides))
