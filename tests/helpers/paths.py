"""Repository paths for tests, independent of where a test module lives under tests/."""
from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
TEST_DATA = REPO_ROOT / "tests" / "data"
DATAGEN_DEFAULTS = REPO_ROOT / "datagen" / "defaults.yaml"
TRAIN_DEFAULTS = REPO_ROOT / "train" / "defaults.yaml"
EXAMPLE_MANIFESTS = REPO_ROOT / "data_manifests" / "examples"
