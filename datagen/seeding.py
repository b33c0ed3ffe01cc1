"""Per-unit seeds of datagen: :func:`slotnet.seeding.derive_seed` under its datagen names.

    unit_seed(cfg.seed, "aug", task, source_id, slot_id, aug_index)  # -> int in [0, 2**63)

``unit_seed`` IS ``derive_seed`` (same bytes), so shards built before the move reproduce exactly.
"""
from __future__ import annotations

from slotnet.seeding import SEED_BITS, derive_fraction, derive_seed

unit_seed = derive_seed
unit_fraction = derive_fraction

__all__ = ["SEED_BITS", "unit_fraction", "unit_seed"]
