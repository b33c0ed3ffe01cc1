"""Slot-Net: SAM-based slot segmentation from a start frame and the |start - end| difference.

Importing this package has no side effects (no model loading, no logging setup, no CUDA init).
"""
from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
__all__ = ["SlotNet", "SlotNetConfig", "__version__"]


def __getattr__(name: str) -> Any:
    # Lazy so `import slotnet.metrics` or the datagen CLI never pays for importing transformers.
    if name in ("SlotNet", "SlotNetConfig"):
        from slotnet import model

        return getattr(model, name)
    raise AttributeError(name)
