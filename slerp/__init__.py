"""SLeRP placement: from one human demonstration to 6-DoF placements in the robot's view.

The Python API (imported lazily, so ``slerp --help`` stays light)::

    from slerp import Placer, default_config, load_scene, write_placement
"""
from __future__ import annotations

from typing import Any

__all__ = ["Placer", "default_config", "load_scene", "write_placement"]


def default_config(overrides: list[str] | None = None, yaml_path: str | None = None) -> Any:
    """``slerp/defaults.yaml`` with an optional YAML file and ``key=value`` overrides over it."""
    from slerp.place import DEFAULTS
    from slotnet.config import load_config

    return load_config(DEFAULTS, yaml_path, list(overrides or []))


def __getattr__(name: str) -> Any:
    if name == "Placer":
        from slerp.place import Placer

        return Placer
    if name == "load_scene":
        from slerp.scene import load_scene

        return load_scene
    if name == "write_placement":
        from slerp.output import write_placement

        return write_placement
    raise AttributeError(f"module 'slerp' has no attribute {name!r}")
