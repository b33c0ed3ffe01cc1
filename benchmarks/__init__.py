"""Benchmarks and the cross-domain dev set, run from the repository root as ``python -m benchmarks.<name>``."""
