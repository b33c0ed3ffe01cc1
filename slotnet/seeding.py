"""Derived seeds: every unit of work gets its own seed from what it is, never from a shared stream.

    derive_seed(cfg.seed, "aug", task, source_id, slot_id, aug_index)  # -> int in [0, 2**63)

A derived seed therefore does not depend on how many units ran before it, on which rank, worker
or thread runs it, or on whether the run was resumed: that is what makes builds and training
streams reproducible. This is the project's only seed derivation; its values are pinned by a
golden test, because every shard and training stream depends on them.
"""
from __future__ import annotations

import hashlib
import json

SEED_BITS = 63
SeedPart = str | int | float | bool | None


def derive_seed(base_seed: int, *parts: SeedPart) -> int:
    """A 63-bit seed: the first 8 bytes (big-endian) of sha256 of ``[base_seed, *parts]``, shifted right by 1.

    The encoding is canonical JSON, so ``derive_seed(0, "a", 1)`` differs from ``derive_seed(0, "a1")``
    and from ``derive_seed(0, "a", "1")``. Parts must be JSON scalars (a ``TypeError`` otherwise).
    """
    payload = json.dumps([int(base_seed), *parts], separators=(",", ":"), ensure_ascii=True)
    digest = hashlib.sha256(payload.encode("ascii")).digest()
    return int.from_bytes(digest[:8], "big") >> (64 - SEED_BITS)


def derive_fraction(base_seed: int, *parts: SeedPart) -> float:
    """A deterministic number in [0, 1) from the same hash (e.g. to order sources for splits)."""
    return derive_seed(base_seed, *parts) / float(1 << SEED_BITS)

