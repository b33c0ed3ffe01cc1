"""Subcommands of the `slotnet` CLI (one module each)."""
