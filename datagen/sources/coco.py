"""source ``coco``: users' object-centric photos annotated in COCO JSON (read with pycocotools).

``datagen build --source coco:ANNOTATIONS.json --images DIR`` (config keys ``source.coco``,
``source.images``). The format is standard COCO with two additions::

    {"categories":  [{"id": 1, "name": "mug on coaster"}],            # a category is a TASK
     "images":      [{"id": 7, "file_name": "mugs_01.jpg", "width": 640, "height": 480,
                      "relations": [{"subject_id": 71, "object_id": 70, "predicate": "placed_in"}]}],
     "annotations": [{"id": 70, "image_id": 7, "category_id": 1, "role": "slot",   "segmentation": [[x, y, ...]]},
                     {"id": 71, "image_id": 7, "category_id": 1, "role": "object", "segmentation": {"size": [480, 640], "counts": "..."},
                      "name": "mug"},
                     {"id": 72, "image_id": 7, "category_id": 1, "role": "foreground", "segmentation": ...}]}

* ``role`` (our attribute) tells annotations apart: ``"slot"`` = the slot region as seen when
  empty, ``"object"`` = a pick object sitting in a slot, optional ``"foreground"`` = what the
  outpainter must keep (default: the whole photo, alpha all ones).
* ``segmentation`` is COCO polygons or RLE (compressed string or uncompressed counts list).
* ``relations`` on the image: ``{"subject_id": OBJECT_ANN, "object_id": SLOT_ANN, "predicate":
  "placed_in"}`` reads "the pick object is placed in the slot". Every slot and every object must
  be in exactly one relation.
* An annotation may carry ``"name"`` (the pick object's name, for prompts); default: the task's pick.

Photos have no true start image: ``start_image`` is ``None`` and a removal backend makes it.
A bad item (missing/undecodable file, size mismatch, mask outside the image or empty, unknown
role, slot without an object, broken relation) is a :class:`SampleError` naming the image and
annotation id: the pipeline skips the image, counts it in the manifest and goes on.
"""
from __future__ import annotations

import contextlib
import importlib
import io
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.config import Config
from slotnet.errors import SampleError, UserError
from slotnet.fsutil import read_json_object
from slotnet.imageio import decode_image
from slotnet.triplets import slugify

ROLES = ("slot", "object", "foreground")
PREDICATE = "placed_in"
POLYGON_TOLERANCE_PX = 1.0  # annotation tools put vertices on the border (x == width)


def _norm(name: str) -> str:
    return " ".join(slugify(str(name)).split("_"))


def task_pick_name(task: str) -> str:
    """The pick object's name of a task (registry, else the text before " in "/" on ")."""
    try:
        from datagen.tasks import get_task

        return get_task(task).pick
    except Exception:  # a photo task need not be in the registry
        for sep in (" in ", " on ", " into "):
            if sep in task:
                return task.split(sep, 1)[0].strip()
        return task


def coco_source_id(image: dict[str, Any]) -> str:
    """``mugs_01.jpg`` with id 7 -> ``mugs_01_7`` (unique, no dots: it prefixes sample keys)."""
    stem = slugify(Path(str(image.get("file_name", ""))).stem)[:40] or "img"
    return f"{stem}_{image['id']}"


def decode_segmentation(ann: dict[str, Any], height: int, width: int, where: str) -> np.ndarray:
    """COCO polygons / RLE -> bool (H, W); a mask outside the image or an empty one is a SampleError."""
    from pycocotools import mask as mask_utils

    seg = ann.get("segmentation")
    try:
        if isinstance(seg, list):
            if not seg or not all(isinstance(p, list) and len(p) >= 6 and len(p) % 2 == 0 for p in seg):
                raise SampleError(f"{where}: segmentation polygons must be lists of >= 3 (x, y) points")
            coords = np.asarray([c for p in seg for c in p], dtype=np.float64)
            xs, ys = coords[0::2], coords[1::2]
            tol = POLYGON_TOLERANCE_PX
            if xs.min() < -tol or ys.min() < -tol or xs.max() > width + tol or ys.max() > height + tol:
                raise SampleError(f"{where}: polygon reaches ({xs.min():.0f}..{xs.max():.0f}, {ys.min():.0f}..{ys.max():.0f}), "
                                  f"outside the {width}x{height} image")
            rle = mask_utils.merge(mask_utils.frPyObjects(seg, height, width))
        elif isinstance(seg, dict) and "counts" in seg and "size" in seg:
            if [int(v) for v in seg["size"]] != [height, width]:
                raise SampleError(f"{where}: RLE size {seg['size']} is not the image size [{height}, {width}]")
            if isinstance(seg["counts"], list):
                if sum(int(c) for c in seg["counts"]) != height * width:
                    raise SampleError(f"{where}: RLE counts cover {sum(seg['counts'])} pixels, the image has {height * width}")
                rle = mask_utils.frPyObjects(seg, height, width)
            else:
                rle = {"size": [height, width], "counts": seg["counts"].encode() if isinstance(seg["counts"], str) else seg["counts"]}
        else:
            raise SampleError(f"{where}: segmentation must be polygons or RLE {{size, counts}}")
        mask = mask_utils.decode(rle).astype(bool)
    except SampleError:
        raise
    except Exception as err:  # pycocotools raises bare exceptions on garbage
        raise SampleError(f"{where}: undecodable segmentation ({type(err).__name__}: {err})") from None
    if mask.ndim == 3:
        mask = mask.any(axis=2)
    if mask.shape != (height, width):
        raise SampleError(f"{where}: mask is {mask.shape[1]}x{mask.shape[0]}, the image is {width}x{height}")
    if not mask.any():
        raise SampleError(f"{where}: the mask is empty")
    return mask


def encode_rle(mask: np.ndarray) -> dict[str, Any]:
    """bool (H, W) -> JSON-able compressed COCO RLE ``{"size": [H, W], "counts": str}``."""
    from pycocotools import mask as mask_utils

    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(v) for v in rle["size"]], "counts": rle["counts"].decode("ascii")}


class CocoSource:
    """Object-centric photos + slot/object annotations from one COCO JSON file."""

    name: ClassVar[str] = "coco"
    priority: ClassVar[int] = 100  # when source.coco is set, auto takes it over the renderer
    auto: ClassVar[bool] = True
    oracle: ClassVar[bool] = False  # photos carry no true start image

    @classmethod
    def available(cls, cfg: Config, context: dict) -> tuple[bool, str]:
        if not cfg.source.coco:
            return False, "source.coco is not set (--source coco:FILE)"
        if not Path(cfg.source.coco).is_file():
            return False, f"source.coco {cfg.source.coco} does not exist"
        if not cfg.source.images:
            return False, "source.images is not set (--images DIR)"
        if not Path(cfg.source.images).is_dir():
            return False, f"source.images {cfg.source.images} is not a folder"
        try:
            importlib.import_module("pycocotools")
        except ImportError as err:
            return False, f"pycocotools is not importable: {err}"
        return True, f"COCO annotations {cfg.source.coco}"

    def __init__(self, cfg: Config) -> None:
        ok, reason = self.available(cfg, {})
        if not ok:
            raise UserError(reason)
        from pycocotools.coco import COCO

        self.path = Path(cfg.source.coco)
        self.images_dir = Path(cfg.source.images)
        raw = read_json_object(self.path)
        for key in ("images", "annotations", "categories"):
            if not isinstance(raw.get(key) if isinstance(raw, dict) else None, list):
                raise UserError(f"{self.path}: field {key!r} must be a list")
        for i, image in enumerate(raw["images"]):
            if not isinstance(image, dict) or not all(k in image for k in ("id", "file_name", "width", "height")):
                raise UserError(f"{self.path}: images[{i}] needs id, file_name, width and height")
        for i, cat in enumerate(raw["categories"]):
            if not isinstance(cat, dict) or "id" not in cat or "name" not in cat:
                raise UserError(f"{self.path}: categories[{i}] needs id and name")
        for i, ann in enumerate(raw["annotations"]):
            if not isinstance(ann, dict) or not all(k in ann for k in ("id", "image_id", "category_id")):
                raise UserError(f"{self.path}: annotations[{i}] needs id, image_id and category_id")
        coco = COCO()
        coco.dataset = raw
        with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints progress
            coco.createIndex()
        self.coco = coco
        self._task_cache: dict[str, list[int]] = {}

    def tasks(self) -> list[str]:
        """The category names (tasks) of this file."""
        return [c["name"] for c in self.coco.dataset["categories"]]

    def _category_ids(self, task: str) -> set[int]:
        wanted = {_norm(task)}
        try:
            from datagen.tasks import get_task

            wanted.add(_norm(get_task(task).name))
        except Exception:  # tasks outside the registry match by name
            pass
        return {c["id"] for c in self.coco.dataset["categories"] if _norm(c["name"]) in wanted}

    def _image_ids(self, task: str) -> list[int]:
        if task not in self._task_cache:
            cats = self._category_ids(task)
            ids = {a["image_id"] for a in self.coco.dataset["annotations"] if a["category_id"] in cats}
            self._task_cache[task] = sorted(i for i in ids if i in self.coco.imgs)
        return self._task_cache[task]

    def source_ids(self, task: str) -> list[str]:
        return sorted(coco_source_id(self.coco.imgs[i]) for i in self._image_ids(task))

    def _find(self, task: str, source_id: str) -> dict[str, Any]:
        for image_id in self._image_ids(task):
            if coco_source_id(self.coco.imgs[image_id]) == source_id:
                return self.coco.imgs[image_id]
        raise SampleError(f"{self.path}: no image with source id {source_id!r} for task {task!r}")

    def load(self, task: str, source_id: str, seed: int) -> ObjectCentricImage:
        """One annotated photo -> ObjectCentricImage with one SlotAnnotation per placed_in relation."""
        info = self._find(task, source_id)
        image_id = info["id"]
        where = f"{self.path.name} image {image_id} ({info['file_name']})"
        file = self.images_dir / str(info["file_name"])
        if not file.is_file():
            raise SampleError(f"{where}: image file {file} does not exist")
        end_image = decode_image(file.read_bytes(), str(file))
        height, width = end_image.shape[:2]
        if (int(info["height"]), int(info["width"])) != (height, width):
            raise SampleError(f"{where}: the file is {width}x{height}, the json says {info['width']}x{info['height']}")
        cats = self._category_ids(task)
        anns = {a["id"]: a for a in self.coco.imgToAnns.get(image_id, []) if a["category_id"] in cats}
        masks: dict[int, np.ndarray] = {}
        for ann_id, ann in sorted(anns.items()):
            role = ann.get("role")
            if role not in ROLES:
                raise SampleError(f"{where} annotation {ann_id}: role must be one of {', '.join(ROLES)}, got {role!r}")
            masks[ann_id] = decode_segmentation(ann, height, width, f"{where} annotation {ann_id}")
        slot_of_object: dict[int, int] = {}
        object_of_slot: dict[int, int] = {}
        for k, rel in enumerate(info.get("relations") or []):
            rwhere = f"{where} relations[{k}]"
            if not isinstance(rel, dict) or rel.get("predicate") != PREDICATE:
                raise SampleError(f"{rwhere}: predicate must be {PREDICATE!r}")
            obj_id, slot_id = rel.get("subject_id"), rel.get("object_id")
            if obj_id not in anns or anns[obj_id].get("role") != "object":
                raise SampleError(f"{rwhere}: subject_id {obj_id} is not an object annotation of this image")
            if slot_id not in anns or anns[slot_id].get("role") != "slot":
                raise SampleError(f"{rwhere}: object_id {slot_id} is not a slot annotation of this image")
            if obj_id in slot_of_object or slot_id in object_of_slot:
                raise SampleError(f"{rwhere}: annotation {obj_id if obj_id in slot_of_object else slot_id} is in two relations")
            slot_of_object[obj_id], object_of_slot[slot_id] = slot_id, obj_id
        for ann_id, ann in sorted(anns.items()):
            if ann["role"] == "slot" and ann_id not in object_of_slot:
                raise SampleError(f"{where} annotation {ann_id}: slot without an object (no placed_in relation)")
            if ann["role"] == "object" and ann_id not in slot_of_object:
                raise SampleError(f"{where} annotation {ann_id}: object in no slot (no placed_in relation)")
        if not object_of_slot:
            raise SampleError(f"{where}: no filled slot (no slot/object annotations of task {task!r})")
        pick = task_pick_name(task)
        slots = []
        for index, slot_ann_id in enumerate(sorted(object_of_slot)):
            obj_ann_id = object_of_slot[slot_ann_id]
            name = str(anns[obj_ann_id].get("name") or pick)
            slots.append(SlotAnnotation(slot_id=index, slot_mask=masks[slot_ann_id], object_mask=masks[obj_ann_id],
                                        start_image=None, object_name=name))
        foreground = [masks[i] for i, a in anns.items() if a["role"] == "foreground"]
        if foreground:
            alpha = np.logical_or.reduce(foreground).astype(np.float32)
            for slot in slots:  # whatever is annotated must survive outpainting
                alpha[slot.object_mask | slot.slot_mask] = 1.0
        else:
            alpha = np.ones((height, width), dtype=np.float32)
        params = {"coco_file": str(self.path), "coco_image_id": image_id, "file_name": info["file_name"],
                  "slot_annotation_ids": sorted(object_of_slot),
                  "object_annotation_ids": [object_of_slot[s] for s in sorted(object_of_slot)]}
        return ObjectCentricImage(source_id=source_id, task=task, end_image=end_image, foreground_alpha=alpha, slots=slots, params=params)


BACKEND = CocoSource
