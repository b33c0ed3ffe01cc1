"""`datagen export-coco --task TASK [--task ...] --out DIR [--config YAML] [key=value ...]`.

Writes procedural object-centric sources in the COCO format the ``coco`` source reads
(``DIR/annotations.json`` + ``DIR/images/SOURCE_ID.png``), so users see the format and the photo
path is tested round trip: ``datagen build --source coco:DIR/annotations.json --images DIR/images``
reads back exactly the masks the renderer drew. Masks are written as compressed RLE (lossless);
``--foreground`` (default on) adds the renderer's foreground alpha as a ``role: foreground`` mask.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from slotnet.config import Config, load_config
from slotnet.errors import SampleError, UserError
from slotnet.fsutil import atomic_write_json
from slotnet.imageio import write_image

DEFAULTS = Path(__file__).resolve().parents[1] / "defaults.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", action="append", required=True, metavar="TASK", help='task name (repeatable; "all" = the registry)')
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder: annotations.json + images/")
    parser.add_argument("--config", type=Path, metavar="YAML", help="YAML with datagen keys (num_sources, seed, source.size)")
    parser.add_argument("--foreground", action=argparse.BooleanOptionalAction, default=True,
                        help="also write the foreground (placement object) mask as a role=foreground annotation")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing annotations.json in DIR")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="dotted config overrides, e.g. num_sources=2 seed=1")


def export(cfg: Config, tasks: list[str], out: Path, foreground: bool = True) -> dict:
    """Render ``num_sources`` procedural sources per task into ``out``; returns the COCO dict written."""
    from datagen.pipeline import source_seed
    from datagen.sources import SOURCES
    from datagen.sources.coco import PREDICATE, encode_rle

    source = SOURCES.create("procedural", cfg)
    image_dir = out / "images"
    image_dir.mkdir(parents=True, exist_ok=True)
    dataset: dict = {"info": {"description": "datagen export-coco (procedural sources)", "seed": int(cfg.seed)},
                     "categories": [], "images": [], "annotations": []}
    skipped: list[str] = []
    next_ann = 1
    for cat_id, task in enumerate(tasks, start=1):
        dataset["categories"].append({"id": cat_id, "name": task, "supercategory": "task"})
        for sid in sorted(source.source_ids(task))[: int(cfg.num_sources)]:
            try:
                image = source.load(task, sid, source_seed(cfg, task, sid))
            except SampleError as err:
                skipped.append(str(err))
                continue
            image_id = len(dataset["images"]) + 1
            file_name = f"{image.source_id}.png"
            write_image(image_dir / file_name, image.end_image)  # atomic, like every output
            height, width = image.size
            relations = []

            # image_id / cat_id bound as defaults: the values of this iteration, not the loop's last
            def add(mask: np.ndarray, role: str, image_id: int = image_id, cat_id: int = cat_id, **extra: object) -> int:
                nonlocal next_ann
                ys, xs = np.nonzero(mask)
                bbox = [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)] if xs.size else [0] * 4
                dataset["annotations"].append({"id": next_ann, "image_id": image_id, "category_id": cat_id, "role": role,
                                               "segmentation": encode_rle(mask), "area": int(mask.sum()), "bbox": bbox,
                                               "iscrowd": 0, **extra})
                next_ann += 1
                return next_ann - 1

            if foreground:
                add(image.foreground_alpha > 0.5, "foreground")
            for slot in image.slots:
                slot_ann = add(slot.slot_mask, "slot")
                object_ann = add(slot.object_mask, "object", name=slot.object_name or None)
                relations.append({"subject_id": object_ann, "object_id": slot_ann, "predicate": PREDICATE})
            dataset["images"].append({"id": image_id, "file_name": file_name, "width": int(width), "height": int(height),
                                      "relations": relations, "procedural_source_id": image.source_id})
    if skipped:
        dataset["info"]["skipped"] = skipped
    atomic_write_json(out / "annotations.json", dataset, indent=1)
    return dataset


def run(args: argparse.Namespace) -> int:
    from datagen.pipeline.run import make_out_dir
    from datagen.tasks import resolve_tasks

    cfg = load_config(DEFAULTS, args.config, args.overrides)
    tasks = [spec.name for spec in resolve_tasks(args.task)]
    out: Path = args.out
    if (out / "annotations.json").exists() and not args.overwrite:
        raise UserError(f"--out {out}: annotations.json exists (use --overwrite)")
    make_out_dir(out)
    dataset = export(cfg, tasks, out, foreground=args.foreground)
    print(f"datagen export-coco: {len(dataset['images'])} images, {len(dataset['annotations'])} annotations, "
          f"{len(tasks)} tasks -> {out / 'annotations.json'} (images in {out / 'images'})", flush=True)
    return 0
