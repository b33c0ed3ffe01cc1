"""``slotnet.seeding`` under the names ``slerp/benchmark.py`` imports (``unit_seed``, ``unit_fraction``).

Everything else imports :mod:`slotnet.seeding` directly.
"""
from __future__ import annotations

from slotnet.seeding import SEED_BITS, derive_fraction, derive_seed

unit_seed = derive_seed
unit_fraction = derive_fraction

__all__ = ["SEED_BITS", "unit_fraction", "unit_seed"]
