"""Per-unit seeds: every unit of work derives its own seed from what it is, never from a shared stream.

    unit_seed(cfg.seed, "aug", task, source_id, slot_id, aug_index)  # -> int in [0, 2**63)

The seed of a unit therefore does not depend on how many units ran before it, on which rank or
worker runs it, or on whether the build was resumed: that is what makes builds reproducible.
"""
from __future__ import annotations

import hashlib
import json
from typing import Any

SEED_BITS = 63


def unit_seed(base_seed: int, *parts: Any) -> int:
    """A 63-bit seed from sha256 of ``[base_seed, *parts]`` (parts: str / int / float / bool / None).

    The encoding is canonical JSON, so ``unit_seed(0, "a", 1)`` differs from ``unit_seed(0, "a1")``.
    """
    payload = json.dumps([int(base_seed), *parts], separators=(",", ":"), ensure_ascii=True)
    digest = hashlib.sha256(payload.encode("ascii")).digest()
    return int.from_bytes(digest[:8], "big") >> (64 - SEED_BITS)


def unit_fraction(base_seed: int, *parts: Any) -> float:
    """A deterministic number in [0, 1) from the same hash (used to order sources for splits)."""
    return unit_seed(base_seed, *parts) / float(1 << SEED_BITS)
