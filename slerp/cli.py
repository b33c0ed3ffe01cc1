"""The ``slerp`` command line (placeholder until the placement package lands)."""
from __future__ import annotations


def main(argv: list[str] | None = None) -> int:
    raise SystemExit("slerp: not implemented yet")
