"""`datagen build --task TASK [--task ...|all] --out DIR [--config YAML] [--overwrite] [key=value ...]`."""
from __future__ import annotations

import argparse
from pathlib import Path

from slotnet.config import load_config
from slotnet.errors import UserError

DEFAULTS = Path(__file__).resolve().parents[1] / "defaults.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", action="append", required=True, metavar="TASK",
                        help='task name, e.g. "egg in egg carton" (repeatable; "all" = the whole registry)')
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder (created with its parents if missing)")
    parser.add_argument("--config", type=Path, metavar="YAML", help="YAML with datagen keys (see datagen/defaults.yaml)")
    parser.add_argument("--overwrite", action="store_true", help="replace a previous build in DIR (otherwise resume or refuse)")
    parser.add_argument("--source", metavar="procedural|scene3d|coco:FILE",
                        help="source of object-centric images (default: source.backend)")
    parser.add_argument("--images", metavar="DIR", help="image folder of a coco source")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True, help="show a progress bar")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="dotted config overrides, e.g. num_sources=4 canvas.size=512")


def source_overrides(source: str | None, images: str | None) -> list[str]:
    """``--source`` / ``--images`` as config overrides."""
    out: list[str] = []
    if source is not None:
        if source in ("procedural", "scene3d"):
            out.append(f"source.backend={source}")
        elif source.startswith("coco:") and len(source) > 5:
            coco_file = Path(source[5:])
            if not coco_file.is_file():
                raise UserError(f"--source {source}: annotation file {coco_file} does not exist")
            out += ["source.backend=coco", f"source.coco={coco_file}"]
        else:
            raise UserError(f"--source {source!r}: use procedural or coco:FILE, or scene3d")
    if images is not None:
        if not Path(images).is_dir():
            raise UserError(f"--images {images}: folder does not exist")
        out.append(f"source.images={images}")
    return out


def run(args: argparse.Namespace) -> int:
    from datagen.pipeline import build, dist_env, stderr_log
    from datagen.tasks import resolve_tasks

    cfg = load_config(DEFAULTS, args.config, [*args.overrides, *source_overrides(args.source, args.images)])
    tasks = [spec.name for spec in resolve_tasks(args.task)]
    rank, world = dist_env()
    result = build(cfg, tasks, args.out, overwrite=args.overwrite, log=stderr_log, progress=args.progress)
    rate = result.written / result.seconds if result.seconds > 0 else 0.0
    if result.manifest is None:
        stderr_log(f"rank {rank}/{world}: {result.written} triplets in {result.written_shards} shards, "
                   f"{result.seconds:.1f} s, {rate:.2f} triplets/s")
        return 0
    m = result.manifest
    kept = f", kept {result.kept_shards} complete shards" if result.kept_shards else ""
    skipped = f", skipped {m['skipped_count']} items (see manifest)" if m["skipped_count"] else ""
    splits = " ".join(f"{name} {v['triplets']}" for name, v in m["splits"].items())
    print(f"datagen: {m['triplets']} triplets ({splits}), {len(m['shards'])} shards, {result.seconds:.1f} s, "
          f"{rate:.2f} triplets/s (this run: {result.written}{kept}{skipped}) -> {result.out.resolve()}", flush=True)
    return 0
