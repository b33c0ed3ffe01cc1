"""``slerp evaluate``: the paper's five metrics (Table 1) over scene folders with ``gt.json``.

Per scene, for the demonstrated slot (the first slot of the prediction and of the ground truth):

1. **Obj**: IoU of the robot-view object mask (%);
2. **Slot**: IoU of the demonstrated slot mask (%);
3. **Prec.**: the object's point cloud (the ground-truth robot object mask lifted with the robot
   depth) is moved by the predicted transform and projected onto the robot view (nearest pixel,
   no hole filling); precision of that mask against ``placed_object_masks[0]`` (%);
4. **CD**: Chamfer distance (metres) between the object cloud moved by the predicted and by the
   ground-truth transform: ``(mean_p min_g |p-g| + mean_g min_p |g-p|) / 2`` on at most
   ``CHAMFER_POINTS`` evenly strided points of each;
5. **EMD**: Earth mover's distance (metres) between ``EMD_POINTS`` evenly strided points of each cloud:
   the mean matched distance of the optimal one-to-one assignment. scipy is not in this project's
   environment, so the assignment is solved exactly by :func:`linear_assignment` (Hungarian
   algorithm with potentials, O(n^3), numpy).

Beside them, **mirror**: whether the demonstrated slot went into a slot that the tray's slot layout
makes equivalent (gt.json's ``tray.symmetric_slots``: the turn of a symmetric tray was taken wrong),
counted per setting, so that the ambiguity of plain symmetric trays is measured, not hidden.

A missing output scores as the paper says: an empty mask, and the identity as the transform.
Figures are means over scenes (CD/EMD medians are reported as well), per setting and overall.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from slerp.geometry import apply_transform, lift_mask, projected_mask
from slotnet.errors import SampleError
from slotnet.metrics import mask_scores

CHAMFER_POINTS = 3000
EMD_POINTS = 256
METRICS = ("obj_iou", "slot_iou", "precision", "chamfer_m", "emd_m")
EXTRA_METRICS = ("slot_recall", "all_slots_chamfer_m", "mirror_slot", "human_slot_iou", "human_object_iou", "human_end_object_iou")
SLOT_METRICS = ("slot_recall", "all_slots_chamfer_m")
DEMO_METRICS = ("human_slot_iou", "human_object_iou", "human_end_object_iou")
LABELS = {"obj_iou": "Obj", "slot_iou": "Slot", "precision": "Prec.", "chamfer_m": "CD", "emd_m": "EMD",
          "slot_recall": "Recall", "all_slots_chamfer_m": "CD all", "human_slot_iou": "H slot", "human_object_iou": "H obj",
          "human_end_object_iou": "H end"}


def strided(points: np.ndarray, count: int) -> np.ndarray:
    """At most ``count`` points, evenly strided (deterministic)."""
    if len(points) <= count:
        return points
    return points[np.linspace(0, len(points) - 1, count).round().astype(np.int64)]


def nearest_distances(source: np.ndarray, target: np.ndarray, chunk: int = 1024) -> np.ndarray:
    """For each source point (N, 3), the distance to its nearest target point (M, 3)."""
    out = np.empty(len(source))
    target_sq = (target ** 2).sum(1)
    for start in range(0, len(source), chunk):
        block = source[start:start + chunk]
        sq = (block ** 2).sum(1)[:, None] + target_sq[None, :] - 2.0 * block @ target.T
        out[start:start + chunk] = np.sqrt(np.maximum(sq.min(axis=1), 0.0))
    return out


def chamfer_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer distance in the units of the points (see the module docstring)."""
    if len(a) == 0 or len(b) == 0:
        return math.inf
    return float(0.5 * (nearest_distances(a, b).mean() + nearest_distances(b, a).mean()))


def linear_assignment(cost: np.ndarray) -> np.ndarray:
    """Exact min-cost perfect matching of a square cost matrix (n, n): ``col[i]`` for every row i.

    Hungarian algorithm with row/column potentials (shortest augmenting paths), O(n^3); the inner
    loop over columns is vectorised.
    """
    cost = np.asarray(cost, dtype=np.float64)
    n = cost.shape[0]
    if cost.shape != (n, n):
        raise ValueError(f"cost must be square, got {cost.shape}")
    u = np.zeros(n + 1)
    v = np.zeros(n + 1)
    p = np.zeros(n + 1, np.int64)  # p[j]: row matched to column j (1-based; 0 = none)
    way = np.zeros(n + 1, np.int64)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(n + 1, np.inf)
        used = np.zeros(n + 1, bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            reduced = cost[i0 - 1] - u[i0] - v[1:]
            free = ~used[1:]
            better = free & (reduced < minv[1:])
            minv[1:][better] = reduced[better]
            way[1:][better] = j0
            masked = np.where(free, minv[1:], np.inf)
            j1 = int(np.argmin(masked)) + 1
            delta = masked[j1 - 1]
            u[p[used]] += delta
            v[used] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
    col = np.empty(n, np.int64)
    col[p[1:] - 1] = np.arange(n)
    return col


def earth_movers_distance(a: np.ndarray, b: np.ndarray, count: int = EMD_POINTS) -> float:
    """Mean matched distance of the optimal assignment between ``count`` strided points of each cloud."""
    if len(a) == 0 or len(b) == 0:
        return math.inf
    n = min(count, len(a), len(b))
    pa, pb = strided(a, n), strided(b, n)
    distances = np.sqrt(np.maximum(((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1), 0.0))
    col = linear_assignment(distances)
    return float(distances[np.arange(n), col].mean())


def placed_truth(gt: dict[str, Any], cloud: np.ndarray, index: int) -> np.ndarray | None:
    """The ground-truth placed cloud of slot ``index``: the gt transform applied to ``cloud`` or, for ground
    truth annotated the paper's way (no 4x4), the placed object lifted from the robot-side end frame."""
    if gt.get("transforms") is not None:
        return apply_transform(gt["transforms"][index], cloud) if index < len(gt["transforms"]) else None
    clouds = gt.get("placed_clouds") or []
    return clouds[index] if index < len(clouds) else None


def scene_metrics(pred_object: np.ndarray | None, pred_slot: np.ndarray | None, pred_transform: np.ndarray | None,
                  gt: dict[str, Any], robot_depth: np.ndarray, intrinsics: Any) -> dict[str, float]:
    """The five metrics of one scene (IoU and precision in %, CD and EMD in metres).

    ``None`` predictions are the paper's fallbacks: an empty mask, the identity transform.
    """
    shape = gt["robot_object_mask"].shape
    pred_object = np.zeros(shape, bool) if pred_object is None else pred_object
    pred_slot = np.zeros(shape, bool) if pred_slot is None else pred_slot
    transform = np.eye(4) if pred_transform is None else np.asarray(pred_transform, dtype=np.float64)
    cloud = lift_mask(gt["robot_object_mask"], robot_depth, intrinsics)
    if len(cloud) == 0:
        raise SampleError("gt robot_object_mask has no pixel with depth: the 3-D metrics are undefined")
    gt_placed = placed_truth(gt, cloud, 0)
    if gt_placed is None or len(gt_placed) == 0:
        raise SampleError("gt: no placed object for the demonstrated slot (transforms or robot_end placed mask)")
    pred_placed = apply_transform(transform, cloud)
    projected = projected_mask(pred_placed, intrinsics, shape)
    placed_mask = gt["placed_object_masks"][0]
    n_proj = int(projected.sum())
    precision = float((projected & placed_mask).sum()) / n_proj if n_proj else 0.0
    return {
        "obj_iou": 100.0 * mask_scores(pred_object, gt["robot_object_mask"])["iou"],
        "slot_iou": 100.0 * mask_scores(pred_slot, gt["robot_slot_masks"][0])["iou"],
        "precision": 100.0 * precision,
        "chamfer_m": chamfer_distance(strided(pred_placed, CHAMFER_POINTS), strided(gt_placed, CHAMFER_POINTS)),
        "emd_m": earth_movers_distance(pred_placed, gt_placed),
    }


def every_slot_metrics(pred_slots: list[tuple[np.ndarray, np.ndarray | None]], gt: dict[str, Any], robot_depth: np.ndarray,
                       intrinsics: Any, found_iou: float = 0.5) -> dict[str, float]:
    """Every ground-truth empty slot: the share found (a predicted slot with IoU >= ``found_iou``, each
    prediction used once, best IoU first) in %, and the mean Chamfer distance (m) over all of them, with the
    matched prediction's transform (the identity when unmatched or null)."""
    truths = gt["robot_slot_masks"]
    ious = np.array([[mask_scores(p, t)["iou"] if p.any() else 0.0 for p, _ in pred_slots] for t in truths]).reshape(len(truths), -1)
    match: dict[int, int] = {}
    for flat in np.argsort(-ious, axis=None):
        g, p = np.unravel_index(flat, ious.shape)
        if ious[g, p] < found_iou:
            break
        if g not in match and p not in match.values():
            match[int(g)] = int(p)
    cloud = strided(lift_mask(gt["robot_object_mask"], robot_depth, intrinsics), CHAMFER_POINTS)
    distances = []
    for g in range(len(truths)):
        truth = placed_truth(gt, cloud, g)
        if truth is None:
            continue
        transform = pred_slots[match[g]][1] if g in match else None
        moved = apply_transform(np.eye(4) if transform is None else transform, cloud)
        distances.append(chamfer_distance(moved, strided(truth, CHAMFER_POINTS)))
    return {"slot_recall": 100.0 * len(match) / len(truths),
            "all_slots_chamfer_m": float(np.mean(distances)) if distances else math.nan}


def mirror_slot(pred_slot: np.ndarray | None, gt: dict[str, Any], symmetric: list[int], found_iou: float = 0.5) -> float:
    """1.0 when the predicted demonstrated slot misses the true one (IoU < ``found_iou``) but lands on one of the
    ``symmetric`` ground-truth slots (indices into ``robot_slot_masks``), else 0.0."""
    truths = gt["robot_slot_masks"]
    if pred_slot is None or not pred_slot.any() or mask_scores(pred_slot, truths[0])["iou"] >= found_iou:
        return 0.0
    return float(any(mask_scores(pred_slot, truths[k])["iou"] >= found_iou for k in symmetric if 0 < k < len(truths)))


def read_tray_entry(folder: Path) -> dict[str, Any] | None:
    """gt.json's ``tray`` description, when it has ``symmetric_slots`` (else None)."""
    from slotnet.fsutil import read_json_object

    entry = read_json_object(folder / "gt.json").get("tray")
    if not isinstance(entry, dict) or not isinstance(entry.get("symmetric_slots"), list):
        return None
    return entry


def demonstration_metrics(demo: Any, human_masks: dict[str, np.ndarray]) -> dict[str, float]:
    """Human-frame IoUs (%) of the demonstration stage: slot and object on human_start, object on human_end."""
    return {"human_slot_iou": 100.0 * mask_scores(demo.slot_mask, human_masks["slot_mask"])["iou"],
            "human_object_iou": 100.0 * mask_scores(demo.object_mask, human_masks["object_mask"])["iou"],
            "human_end_object_iou": 100.0 * mask_scores(demo.end_object_mask, human_masks["end_object_mask"])["iou"]}


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Means (and medians) over scenes of every metric the records carry."""
    out: dict[str, Any] = {"n": len(records)}
    names = [m for m in (*METRICS, *EXTRA_METRICS) if records and all(m in r["metrics"] for r in records)]
    for name in names:
        values = np.array([r["metrics"][name] for r in records], dtype=np.float64)
        out[name] = float(np.nanmean(values)) if np.isfinite(values).any() else None
        out[name + "_median"] = float(np.nanmedian(values)) if np.isfinite(values).any() else None
    if "mirror_slot" in names:
        out["mirror_slot_count"] = int(sum(r["metrics"]["mirror_slot"] for r in records))
    return out


def find_scenes(root: str | Path) -> list[Path]:
    """Every folder under ``root`` (or ``root`` itself) holding a ``gt.json``, sorted."""
    root = Path(root)
    if (root / "gt.json").is_file():
        return [root]
    return sorted(p.parent for p in root.rglob("gt.json"))


def read_human_masks(folder: Path, shape: tuple[int, int], keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    """gt.json's ``human_masks`` entries named by ``keys`` as bool masks of ``shape``."""
    from slotnet.errors import UserError
    from slotnet.fsutil import read_json_object
    from slotnet.imageio import read_mask

    entry = read_json_object(folder / "gt.json").get("human_masks")
    if not isinstance(entry, dict):
        raise UserError(f"{folder / 'gt.json'}: field human_masks is missing")
    out = {}
    for key in keys:
        if not isinstance(entry.get(key), str):
            raise UserError(f"{folder / 'gt.json'}: field human_masks.{key} must be a PNG path")
        out[key] = read_mask(folder / entry[key], shape)
    return out


HUMAN_KEYS = ("slot_mask", "object_mask", "end_object_mask")
GIVEN_ARGS = {"slot_mask": "human_slot_mask", "object_mask": "human_object_mask", "end_object_mask": "human_end_object_mask"}


def evaluate_one(folder: Path, placer: Any, cfg: Any, human_masks: str, human_source: str, out: Path | None,
                 stage: str = "all") -> dict[str, Any]:
    """One scene's record (metrics, timings, the chosen video frames)."""
    from slerp.output import write_placement
    from slerp.scene import load_scene

    scene = load_scene(folder, allow_missing_depth=cfg.depth.backend != "sensor", with_gt=True, human_source=human_source,
                       video_cfg=cfg)
    shape = scene.shape("human_start")
    given = {}
    if human_masks in ("given", "slot"):
        keys = HUMAN_KEYS if human_masks == "given" else HUMAN_KEYS[:1]
        given = {GIVEN_ARGS[k]: v for k, v in read_human_masks(folder, shape, keys).items()}
    started = time.perf_counter()
    if stage == "demonstration":
        demo, _, _, video = placer.demonstrate(scene, **given)
        metrics = demonstration_metrics(demo, read_human_masks(folder, shape, HUMAN_KEYS))
        return {"scene": str(folder), "setting": scene.gt.get("setting") or "all", "metrics": metrics,  # type: ignore[union-attr]
                "seconds": round(time.perf_counter() - started, 3), "video": video, "sources": demo.sources}
    placement = placer.place(scene, **given)
    seconds = time.perf_counter() - started
    first = placement.slots[0] if placement.slots else None
    robot_depth = scene.depths["robot"]
    assert scene.gt is not None and robot_depth is not None
    metrics = scene_metrics(placement.robot_object_mask if placement.robot_object_mask.any() else None,
                            first.mask if first is not None and first.mask.any() else None,
                            None if first is None else first.transform, scene.gt, robot_depth, scene.camera("robot"))
    metrics.update(every_slot_metrics([(s.mask, s.transform) for s in placement.slots], scene.gt, robot_depth, scene.camera("robot")))
    tray = read_tray_entry(folder)
    if tray is not None:
        metrics["mirror_slot"] = mirror_slot(first.mask if first is not None else None, scene.gt,
                                             [int(k) for k in tray["symmetric_slots"]])
    if scene.gt.get("has_human_masks"):
        metrics.update(demonstration_metrics(placement.demonstration, read_human_masks(folder, shape, HUMAN_KEYS)))
    if out is not None:
        write_placement(placement, scene, out / folder.name)
    return {"scene": str(folder), "setting": scene.gt.get("setting") or "all", "metrics": metrics,
            "seconds": round(seconds, 3), "reason": None if first is None else first.reason, "video": placement.video,
            "slots_predicted": len(placement.slots), "slots_gt": len(scene.gt["robot_slot_masks"]),
            "tray": None if tray is None else {k: tray.get(k) for k in ("kind", "plain", "detail", "symmetric_slots")},
            "tray_turn": placement.tray}


def evaluate_scenes(scene_dirs: list[Path], cfg: Any, checkpoint: str | None, human_masks: str = "predicted",
                    out: Path | None = None, log: Any = print, human_source: str = "auto", stage: str = "all",
                    progress: bool = True) -> dict[str, Any]:
    """Run placement on every scene; bad scenes (any :class:`UserError` while reading them) are skipped and counted."""
    from slerp.place import Placer
    from slotnet.errors import UserError
    from slotnet.progress import progress_bar

    placer = Placer(cfg, checkpoint)
    records: list[dict[str, Any]] = []
    skipped: list[dict[str, str]] = []
    for folder in progress_bar(len(scene_dirs), "slerp evaluate", "scene", enabled=progress, iterable=scene_dirs):
        try:
            record = evaluate_one(folder, placer, cfg, human_masks, human_source, out, stage)
        except UserError as err:
            skipped.append({"scene": str(folder), "reason": str(err)})
            log(f"skipped {folder}: {err}")
            continue
        records.append(record)
        m = record["metrics"]
        if stage == "demonstration":
            log(f"{folder.name}: " + ", ".join(f"{LABELS[k]} {m[k]:.1f}" for k in DEMO_METRICS) + f" ({record['seconds']:.2f} s)")
            continue
        log(f"{folder.name}: obj {m['obj_iou']:.1f} slot {m['slot_iou']:.1f} prec {m['precision']:.1f} "
            f"CD {m['chamfer_m'] * 1000:.2f} mm EMD {m['emd_m'] * 1000:.2f} mm, recall {m['slot_recall']:.0f} "
            f"({record['seconds']:.2f} s)")
    settings = sorted({r["setting"] for r in records})
    return {
        "settings": {s: summarise([r for r in records if r["setting"] == s]) for s in settings},
        "overall": summarise(records),
        "skipped": {"count": len(skipped), "scenes": skipped},
        "scenes": records,
        "backends": placer.backends,
        "checkpoint": checkpoint,
        "human_masks": human_masks,
        "human_source": human_source,
        "stage": stage,
        "definitions": {"obj_iou": "%", "slot_iou": "%", "precision": "%", "chamfer_m": "metres, mean of both directions",
                        "emd_m": f"metres, exact assignment on {EMD_POINTS} points",
                        "slot_recall": "% of the gt empty slots found with IoU >= 50",
                        "mirror_slot": "share of scenes (mirror_slot_count: how many) whose demonstrated slot went into "
                                       "a slot equivalent under the tray's layout symmetry",
                        "all_slots_chamfer_m": "metres, mean CD over every gt slot (identity when not found)",
                        "human_*_iou": "% on the human frames (the demonstration stage)"},
    }


def format_table(result: dict[str, Any], method: str = "SLeRP", metrics: tuple[str, ...] = METRICS) -> str:
    """A text table like the paper's Table 1: one block of columns per setting, then overall."""
    blocks = list(result["settings"].items()) + [("overall", result["overall"])]
    width = 9 * len(metrics) + 1
    header1 = f"{'':14s}" + "".join(f"| {name + ' (n=' + str(s['n']) + ')':^{width}s}" for name, s in blocks)
    header2 = f"{'Method':14s}" + "".join("| " + " ".join(f"{LABELS[m]:>8s}" for m in metrics) + "  " for _ in blocks)
    lines = [header1, header2, "-" * len(header2)]
    for label, suffix in ((method, ""), ("median", "_median")):
        row = f"{label:14s}"
        for _, s in blocks:
            cells = []
            for m in metrics:
                value = s.get(m + suffix)
                cells.append(f"{'-':>8s}" if value is None else (f"{value * 1000:8.2f}" if m.endswith("_m") else f"{value:8.2f}"))
            row += "| " + " ".join(cells) + "  "
        lines.append(row)
    lines.append("CD / EMD in mm")
    if "slot_recall" in metrics and any("mirror_slot_count" in s for _, s in blocks):
        lines.append("mirror slot (the demonstrated slot placed in one the tray's symmetry makes equivalent): " +
                     ", ".join(f"{name} {s.get('mirror_slot_count', '-')}/{s['n']}" for name, s in blocks))
    if result["skipped"]["count"]:
        lines.append(f"skipped {result['skipped']['count']} bad scene(s)")
    return "\n".join(lines)
