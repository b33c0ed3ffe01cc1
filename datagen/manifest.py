"""The output folder's bookkeeping: build identity, per-shard records (for resume), manifest.json.

Layout of an output folder::

    manifest.json                 the merged manifest (written by rank 0 when every shard is done)
    train-000-000000.tar ...      complete shards only (``*.tar.<random>.tmp`` while being written)
    .datagen/build.json           identity of the build that owns this folder (config hash, tasks, world size)
    .datagen/shards/<shard>.json  one record per COMPLETE shard: count, sha256, bytes, skipped items
    .datagen/ranks/<rank>.heartbeat   rewritten every few seconds while that rank builds
    .datagen/ranks/<rank>.failed      the error that stopped that rank (multi-rank builds)

Resume rule: a shard is kept when its file exists and its size and sha256 equal its record;
anything else of this rank is deleted and redone. Records and manifest contain no timestamps, so a
resumed build ends with the same manifest as an uninterrupted one.
"""
from __future__ import annotations

import importlib.metadata
import json
import platform
import shutil
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from datagen.shards import file_sha256
from slotnet.config import canonical_json, config_hash
from slotnet.errors import UserError
from slotnet.fsutil import TMP_SUFFIX, atomic_write_json, temporary_target
from slotnet.triplets import MANIFEST_NAME, SPLITS

STATE_DIR = ".datagen"
BUILD_FILE = "build.json"
FORMAT = "slotnet-triplets/1"
# keys that change how a build runs but never what it produces
NON_IDENTITY_KEYS = ("workers", "ranks")


def identity_config(cfg: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in cfg.items() if k not in NON_IDENTITY_KEYS}


def build_identity(cfg: Mapping[str, Any], tasks: list[str], world_size: int) -> str:
    """sha256 of what determines the output: config (less ``workers``), task list, world size."""
    return config_hash({"config": identity_config(cfg), "tasks": list(tasks), "world_size": int(world_size)})


def state_dir(out: Path) -> Path:
    return out / STATE_DIR


def record_path(out: Path, shard_name: str) -> Path:
    return state_dir(out) / "shards" / f"{shard_name}.json"


def has_shard_records(out: Path) -> bool:
    """Whether a run before this one recorded a complete shard in ``out`` (this run is a resume)."""
    return any((state_dir(out) / "shards").glob("*.json"))


def write_json(path: Path, data: Any, fsync: bool = True) -> None:
    """A state or manifest file, atomically (:func:`slotnet.fsutil.atomic_write_json`): sorted keys,
    indent 1, so the same content gives the same bytes."""
    atomic_write_json(path, data, indent=1, sort_keys=True, fsync=fsync)


def read_json(path: Path) -> Any | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def existing_identity(out: Path) -> tuple[str | None, str]:
    """(identity, where it came from) of a previous build in ``out``; (None, "") for a fresh folder."""
    build = read_json(state_dir(out) / BUILD_FILE)
    if isinstance(build, dict) and "identity" in build:
        return str(build["identity"]), str(state_dir(out) / BUILD_FILE)
    manifest = read_json(out / MANIFEST_NAME)
    if isinstance(manifest, dict) and "identity" in manifest:
        return str(manifest["identity"]), str(out / MANIFEST_NAME)
    return None, ""


def datagen_files(out: Path) -> list[Path]:
    """Everything a datagen build writes into ``out`` (never other files)."""
    files = sorted(out.glob("*.tar"))
    for path in sorted(out.glob(f"*{TMP_SUFFIX}")):  # temporaries a killed build left
        target = temporary_target(path.name)
        if target is not None and (target.endswith(".tar") or target == MANIFEST_NAME):
            files.append(path)
    if (out / MANIFEST_NAME).exists():
        files.append(out / MANIFEST_NAME)
    return files


def clear_output(out: Path) -> None:
    """``--overwrite``: remove the previous build's shards, manifest and state (nothing else)."""
    for path in datagen_files(out):
        path.unlink(missing_ok=True)
    shutil.rmtree(state_dir(out), ignore_errors=True)


def prepare_output(out: Path, identity: str, summary: Mapping[str, Any], overwrite: bool, rank: int,
                   log: Callable[[str], None], timeout_s: float) -> None:
    """Refuse a folder of another build (unless ``overwrite``), then claim it for this build.

    Rank 0 cleans and writes ``.datagen/build.json``; other ranks wait until it names this build
    (under ``--overwrite``: a claim made at most 30 s before they started), at most ``timeout_s``.
    """
    previous, where = existing_identity(out)
    if previous is not None and previous != identity and not overwrite:
        raise UserError(
            f"--out {out}: holds a build of a different config ({where}: identity {previous[:12]}, this build "
            f"{identity[:12]}); use a new folder or --overwrite"
        )
    if rank != 0:
        started, waited_since = time.time(), time.monotonic()
        while True:
            build = read_json(state_dir(out) / BUILD_FILE)
            # under --overwrite only a claim made around this launch counts (rank 0 clears first)
            fresh = not overwrite or (isinstance(build, dict) and float(build.get("claimed_at", 0)) >= started - 30)
            if isinstance(build, dict) and build.get("identity") == identity and fresh:
                return
            if time.monotonic() - waited_since > timeout_s:
                raise UserError(f"rank {rank}: rank 0 did not claim {out} for this build within {timeout_s:g} s "
                                f"({state_dir(out) / BUILD_FILE}, ranks.timeout_s); start rank 0 with the same command")
            time.sleep(0.2)
    if overwrite and (previous is not None or datagen_files(out)):
        log(f"--overwrite: removing the previous build in {out}")
        clear_output(out)
    write_json(state_dir(out) / BUILD_FILE, {"identity": identity, "claimed_at": time.time(), **summary})


def shard_complete(out: Path, shard_name: str) -> dict[str, Any] | None:
    """The shard's record if the shard file exists and matches it (size and sha256), else None."""
    record = read_json(record_path(out, shard_name))
    path = out / shard_name
    if not isinstance(record, dict) or not path.is_file():
        return None
    if path.stat().st_size != record.get("bytes") or file_sha256(path) != record.get("sha256"):
        return None
    return record


# manifest key -> installed distribution whose version is recorded (read from its metadata: importing
# webdataset would import torch, about 1.2 s per build)
VERSION_DISTRIBUTIONS = {"numpy": "numpy", "webdataset": "webdataset", "yaml": "PyYAML"}


def package_versions() -> dict[str, str]:
    """Versions of what produced the shards: python, datagen, numpy, cv2, webdataset, yaml."""
    import cv2  # imported by every build anyway; its wheel has several names (opencv-python, -headless, -contrib)

    import datagen

    versions = {"python": platform.python_version(), "datagen": datagen.__version__, "cv2": cv2.__version__}
    for key, distribution in VERSION_DISTRIBUTIONS.items():
        try:
            versions[key] = importlib.metadata.version(distribution)
        except importlib.metadata.PackageNotFoundError:
            versions[key] = "missing"
    return versions


def build_manifest(
    cfg: Mapping[str, Any],
    identity: str,
    tasks: list[str],
    world_size: int,
    backends: Mapping[str, Mapping[str, Any]],
    plan_summary: Mapping[str, Any],
    records: Iterable[Mapping[str, Any]],
) -> dict[str, Any]:
    """The merged manifest (no timestamps: a resumed build gives the same bytes)."""
    shards = []
    skipped: list[dict[str, Any]] = []
    splits = {s: {"shards": 0, "triplets": 0, "sources": 0} for s in SPLITS}
    by_backend: dict[str, dict[str, int]] = {}  # which source backend made how many sources and triplets
    for rec in records:
        shards.append({k: rec[k] for k in ("name", "split", "rank", "index", "count", "sha256", "bytes", "sources")})
        for name in rec.get("source_backends", []):
            by_backend.setdefault(name, {"sources": 0, "triplets": 0})["sources"] += 1
        for name, count in rec.get("triplets_by_source", {}).items():
            by_backend.setdefault(name, {"sources": 0, "triplets": 0})["triplets"] += int(count)
        split = splits[rec["split"]]
        split["shards"] += 1
        split["triplets"] += int(rec["count"])
        split["sources"] += len(rec["sources"])
        skipped.extend(rec.get("skipped", []))
    by_stage: dict[str, int] = {}
    for item in skipped:
        by_stage[item["stage"]] = by_stage.get(item["stage"], 0) + 1
    return {
        "format": FORMAT,
        "identity": identity,
        "config_hash": config_hash(identity_config(cfg)),
        "config": json.loads(canonical_json(cfg)),
        "tasks": list(tasks),
        "world_size": int(world_size),
        "versions": package_versions(),
        "backends": {k: dict(v) for k, v in backends.items()},
        "plan": dict(plan_summary),
        "splits": splits,
        "triplets": sum(s["triplets"] for s in splits.values()),
        "source_backends": dict(sorted(by_backend.items())),
        "shards": shards,
        "skipped_count": len(skipped),
        "skipped_by_stage": dict(sorted(by_stage.items())),
        "skipped": skipped,
    }


def write_manifest(out: Path, manifest: Mapping[str, Any]) -> Path:
    path = out / MANIFEST_NAME
    write_json(path, manifest)
    return path
