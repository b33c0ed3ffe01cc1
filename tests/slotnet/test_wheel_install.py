"""The built wheel installs into a fresh venv (not editable) and its CLIs run outside the repository.

The wheel is built offline from a copy of the sources (``pip wheel --no-deps --no-build-isolation``).
The fresh venv sees this interpreter's installed dependencies through a plain path line in a
``.pth`` file: a directory listed that way is put on ``sys.path`` without running the ``.pth`` files
inside it, so the editable install of the repository (an import hook started from such a file)
stays out, and ``datagen`` is imported from the wheel.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("slotnet", "datagen", "train", "slerp")


def run(argv: list[str], cwd: Path, env: dict[str, str], timeout: float = 180) -> subprocess.CompletedProcess:
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{argv}: exit {done.returncode}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    return done


def build_wheel(tmp_path: Path, env: dict[str, str]) -> Path:
    """The project's wheel, built from a copy of its sources (no build/ or egg-info in the checkout)."""
    source = tmp_path / "src"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, source / name)
    for package in PACKAGES:
        shutil.copytree(REPO / package, source / package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q",
         "-w", str(tmp_path / "dist"), str(source)], tmp_path, env)
    (wheel,) = (tmp_path / "dist").glob("slotnet_factory-*.whl")
    return wheel


def fresh_venv(root: Path, env: dict[str, str]) -> Path:
    """A venv without pip whose sys.path ends with this interpreter's site-packages (plain path lines)."""
    run([sys.executable, "-m", "venv", "--without-pip", str(root)], root.parent, env)
    python = root / "bin" / "python"
    site = run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], root.parent, env).stdout.strip()
    shared = dict.fromkeys(sysconfig.get_paths()[key] for key in ("purelib", "platlib"))
    Path(site, "shared_dependencies.pth").write_text("".join(f"{path}\n" for path in shared))
    return python


@pytest.mark.slow
def test_the_wheel_installs_and_runs_outside_the_repository(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(PIP_NO_INDEX="1", PIP_DISABLE_PIP_VERSION_CHECK="1", HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")
    wheel = build_wheel(tmp_path, env)
    python = fresh_venv(tmp_path / "venv", env)
    run([str(python), "-m", "pip", "install", "--no-deps", "--ignore-installed", "-q", str(wheel)], tmp_path, env)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    where = run([str(python), "-c", "import datagen, slotnet; print(datagen.__file__); print(slotnet.__file__)"], outside, env)
    for line in where.stdout.split():
        assert Path(line).is_relative_to(tmp_path / "venv"), where.stdout  # the installed copy, not the checkout
    bin_dir = python.parent
    run([str(bin_dir / "datagen"), "build", "--task", "egg in egg carton", "--out", "D", "num_sources=1", "per_slot=1",
         "canvas.size=96", "--no-progress"], outside, env)
    manifest = json.loads((outside / "D" / "manifest.json").read_text())
    assert manifest["triplets"] >= 1 and list((outside / "D").glob("*.tar"))
    run([str(bin_dir / "slotnet"), "init", "--preset", "tiny", "--out", "C"], outside, env)
    run([str(python), "-m", "slotnet", "init", "--preset", "tiny", "--out", "C2"], outside, env)
    assert (outside / "C" / "model.safetensors").read_bytes() == (outside / "C2" / "model.safetensors").read_bytes()
    assert "license: apache-2.0" in (outside / "C2" / "README.md").read_text()  # the model card
