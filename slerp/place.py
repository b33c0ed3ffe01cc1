"""``slerp place``: one scene folder in, one 6-DoF placement per slot out.

Pipeline (paper Sec. "Correlating to the Robot-view Image"):

1. demonstration masks on the human frames (:mod:`slerp.demonstration`);
2. re-identification of the object and the demonstrated slot in the robot view (``reid``), then the
   similar empty slots (``slots``);
3. 2-D keypoint matching (``matching``) on three patch pairs, each a box around its mask:
   object R <-> H1, object H1 <-> Hn, slot H1 <-> R_i;
4. lifting with depth and intrinsics, Umeyama (no scale) inside RANSAC, and the chain of
   :func:`chain_placement`.

Which transform is which (derivation of the chain). Write p^R for a point of the pick object in the
robot camera frame while it rests where ``robot.jpg`` shows it, p^{H1} for the same material point
in the human camera frame at ``human_start`` and p^{Hn} at ``human_end``; q are points of the slot's
neighbourhood (the rigid placement object).

* ``T^O_{R→H}`` (object, robot -> human): ``p^{H1} = T^O_{R→H} p^R``. Fitted on the object matches
  R <-> H1 with the robot points as source. It contains both the change of camera and the object's
  different resting pose in the two scenes.
* ``T^O_H`` (the person's motion of the object, human camera frame): ``p^{Hn} = T^O_H p^{H1}``.
  Fitted on the object matches H1 <-> Hn.
* ``T^{S_i}_{H→R}`` (slot, human -> robot): ``q^{R} = T^{S_i}_{H→R} q^{H1}`` maps the demonstrated
  slot (and its surroundings) in the human camera frame onto slot i in the robot camera frame.
  Fitted on the slot matches H1 <-> R_i.

At ``human_end`` the object rests in the demonstrated slot; it is rigidly attached to the slot, so the
slot's transform carries it, placed, into slot i of the robot scene:
``p^R_placed = T^{S_i}_{H→R} · p^{Hn} = T^{S_i}_{H→R} · T^O_H · T^O_{R→H} · p^R``, i.e. the paper's
``T_i = T^{S_i}_{H→R} T^O_H T^O_{R→H}``, a transform in the robot camera frame that moves the
object's points from where ``robot.jpg`` shows them to where they are once placed in slot i.
A transform that cannot be fitted (too few RANSAC inliers) makes ``T_i`` null with the reason.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slerp.demonstration import Demonstration, build_demonstration
from slerp.geometry import RigidFit, lift_pixels, ransac_rigid
from slerp.scene import Scene
from slerp.types import Matches, mask_box
from slotnet.errors import UserError
from slotnet.imageio import dilate_mask

DEFAULTS = Path(__file__).with_name("defaults.yaml")


@dataclass
class SlotPlacement:
    """One slot in the robot view and the object's placement transform into it (None: see ``reason``)."""

    mask: np.ndarray
    score: float
    transform: np.ndarray | None
    inliers: int
    reason: str | None
    fits: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass
class Placement:
    robot_object_mask: np.ndarray
    object_score: float
    slots: list[SlotPlacement]
    demonstration: Demonstration
    backends: dict[str, str]
    backend_reasons: list[str]
    models: dict[str, str | None]
    depth_estimated: list[str]
    notes: list[str]
    timings_s: dict[str, float]
    video: dict[str, Any] | None = None
    tray: dict[str, Any] | None = None  # the tray's turn: its cues, confidence and indistinguishable alternatives


def chain_placement(slot_h_to_r: np.ndarray, object_h: np.ndarray, object_r_to_h: np.ndarray) -> np.ndarray:
    """``T_i = T^{S_i}_{H→R} · T^O_H · T^O_{R→H}`` (see the module docstring for the derivation)."""
    return slot_h_to_r @ object_h @ object_r_to_h


def fit_summary(fit: RigidFit) -> dict[str, Any]:
    return {"inliers": fit.inliers, "matches": fit.matches, "rmse_m": fit.rmse_m, "reason": fit.reason}


class Placer:
    """Backends resolved and models loaded once; :meth:`place` runs one scene."""

    def __init__(self, cfg: Any, checkpoint: str | Path | None = None) -> None:
        from slerp.matching import MATCHING
        from slerp.reid import REID
        from slerp.similar import SIMILAR

        self.cfg = cfg
        self.checkpoint = None if checkpoint is None else str(checkpoint)
        self.backends: dict[str, str] = {}
        self.reasons: list[str] = []
        self.stages: dict[str, Any] = {}
        for stage, registry, key in (("reid", REID, cfg.reid.backend), ("slots", SIMILAR, cfg.slots.backend),
                                     ("matching", MATCHING, cfg.matching.backend)):
            name, reason = registry.resolve(str(key), cfg)
            self.backends[stage] = name
            self.reasons.append(reason)
            self.stages[stage] = registry.create(name, cfg)
        from slerp.track import tracker_for

        tracker, reason = tracker_for(cfg)  # cached: build_demonstration gets the same tracker
        self.backends["track"] = tracker.name
        self.reasons.append(reason)
        self.slotnet = None
        self.depth_estimator: Any = None
        self.depth_reason = ""
        self.load_seconds = 0.0
        if self.checkpoint is not None:
            from slerp.slot_model import load_slotnet

            started = time.perf_counter()
            self.slotnet = load_slotnet(self.checkpoint, device=str(cfg.device))
            self.load_seconds = time.perf_counter() - started

    def models(self) -> dict[str, str | None]:
        cfg = self.cfg
        out: dict[str, str | None] = {"slotnet": self.checkpoint}
        if self.backends.get("reid") == "sam2":
            out["reid"] = cfg.reid.model
        if self.backends.get("slots") == "dinov2":
            out["slots"] = cfg.slots.model
        if self.backends.get("matching") == "lightglue":
            out["lightglue"] = cfg.matching.lightglue_model
        if self.backends.get("matching") == "efficientloftr":
            out["efficientloftr"] = cfg.matching.efficientloftr_model
        if self.backends.get("track") == "sam2":
            out["track"] = cfg.track.model
        if self.backends.get("depth") == "depth_anything":
            out["depth"] = cfg.depth.model
        return out

    # ---- depth ---------------------------------------------------------------------------------
    def _fill_depth(self, scene: Scene) -> list[str]:
        from slerp.depth import DEPTH

        missing = [frame for frame, depth in scene.depths.items() if depth is None]
        files = [str(scene.folder / f"{frame}_depth.png") for frame in missing]
        name, reason = DEPTH.resolve(str(self.cfg.depth.backend), self.cfg, {"missing_depth_files": files})
        self.backends["depth"] = name
        self.depth_reason = reason  # per scene: only frames without a depth file need the estimator
        if not missing:
            return []
        if self.depth_estimator is None:
            self.depth_estimator = DEPTH.create(name, self.cfg)
        for frame in missing:
            scene.depths[frame] = self.depth_estimator.estimate(scene.images[frame])
        return missing

    # ---- one pair of patches -> one rigid transform ---------------------------------------------
    def _fit(self, scene: Scene, frame_a: str, keep_a: np.ndarray, frame_b: str, keep_b: np.ndarray,
             box_mask_a: np.ndarray, box_mask_b: np.ndarray, what: str, seed_offset: int) -> RigidFit:
        """Match the boxes around ``box_mask_a`` / ``box_mask_b``, keep matches whose ends lie in
        ``keep_a`` / ``keep_b``, lift both ends and fit ``p_b = T p_a`` with RANSAC."""
        pad = float(self.cfg.matching.box_pad)
        box_a = mask_box(box_mask_a, pad)
        box_b = mask_box(box_mask_b, pad)
        if box_a is None or box_b is None:
            side = frame_a if box_a is None else frame_b
            return RigidFit(None, 0, 0, None, f"{what}: the {side} mask is empty")
        matches: Matches = self.stages["matching"].match(scene.images[frame_a], box_a, scene.images[frame_b], box_b)
        if len(matches):
            keep = _in_mask(matches.points_a, keep_a) & _in_mask(matches.points_b, keep_b)
            matches = matches.subset(keep)
        depth_a, depth_b = scene.depths[frame_a], scene.depths[frame_b]
        assert depth_a is not None and depth_b is not None
        points_a, valid_a = lift_pixels(matches.points_a, depth_a, scene.camera(frame_a))
        points_b, valid_b = lift_pixels(matches.points_b, depth_b, scene.camera(frame_b))
        valid = valid_a & valid_b
        geo = self.cfg.geometry
        fit = ransac_rigid(points_a[valid], points_b[valid], float(geo.inlier_threshold_m), int(geo.min_inliers),
                           int(geo.iterations), int(self.cfg.seed) + seed_offset)
        if fit.transform is None:
            fit.reason = f"{what}: {fit.reason} ({len(matches)} 2-D matches)"
        return fit

    # ---- the scene -------------------------------------------------------------------------------
    def _tabletops(self, scene: Scene) -> dict[str, Any]:
        from slerp.registration import make_view
        from slerp.tabletop import build_tabletop

        views: dict[str, Any] = {}
        for offset, frame in enumerate(("human_start", "human_end", "robot")):
            depth = scene.depths[frame]
            assert depth is not None
            table = build_tabletop(depth, scene.camera(frame), int(self.cfg.seed) + offset,
                                   float(self.cfg.reid.object_height_m), int(self.cfg.reid.min_region_px))
            if table is None:
                raise UserError(f"{scene.folder}: no table plane found in the depth of {frame}")
            views[frame] = make_view(scene.images[frame], table, frame)
        return views

    def _reidentify(self, scene: Scene, demo: Demonstration, views: dict[str, Any], robot_object_mask: np.ndarray | None,
                    robot_slot_mask: np.ndarray | None, notes: list[str]) -> tuple[np.ndarray, float, list[tuple[np.ndarray, float]], Any]:
        """(object mask, its score, [(slot mask, score)] demonstrated first, the reid result or None)."""
        reid = None
        if robot_object_mask is None or robot_slot_mask is None:
            stage = self.stages["reid"]
            if getattr(stage, "uses_depth", False):
                reid = stage.reidentify_rgbd(views["human_start"], demo.object_mask, demo.slot_mask, views["robot"])
            else:
                reid = stage.reidentify(scene.images["human_start"], demo.object_mask, demo.slot_mask, scene.images["robot"])
            notes.extend(f"reid {n}" for n in reid.notes)
        object_mask = robot_object_mask if robot_object_mask is not None else reid.object_mask  # type: ignore[union-attr]
        object_score = 1.0 if robot_object_mask is not None else reid.object_score  # type: ignore[union-attr]
        slot0 = robot_slot_mask if robot_slot_mask is not None else reid.slot_mask  # type: ignore[union-attr]
        slot_masks = [(slot0, 1.0 if robot_slot_mask is not None else reid.slot_score)]  # type: ignore[union-attr]
        if self.cfg.slots.enabled and slot0.any():
            similar = reid.similar if reid is not None and reid.similar is not None else None
            if similar is None:
                similar = self.stages["slots"].find(scene.images["robot"], slot0, object_mask)
                if "robot" in views:
                    from slerp.reid.geometric import empty_in_depth

                    similar = [c for c in similar if empty_in_depth(views["robot"].tabletop, c.mask)]
            slot_masks.extend((candidate.mask, candidate.score) for candidate in similar)
        return object_mask, float(object_score), slot_masks, reid

    def _object_transform(self, scene: Scene, views: dict[str, Any], frame_a: str, mask_a: np.ndarray, frame_b: str,
                          mask_b: np.ndarray, what: str, seed_offset: int) -> tuple[np.ndarray | None, dict[str, Any]]:
        """The rigid transform of the object from ``frame_a`` to ``frame_b``: the best of the keypoint fit and
        the top-face frame hypotheses (:func:`slerp.registration.register_thing`)."""
        from slerp.registration import register_thing

        erode = int(self.cfg.geometry.mask_erode_px)
        fit = self._fit(scene, frame_a, _erode(mask_a, erode), frame_b, _erode(mask_b, erode), mask_a, mask_b, what, seed_offset)
        summary = fit_summary(fit)
        if frame_a not in views or not mask_a.any() or not mask_b.any():
            return fit.transform, summary
        extra = [fit.transform] if fit.transform is not None else []
        transform, score, which = register_thing(views[frame_a], mask_a, views[frame_b], mask_b, extra)
        summary.update(chosen=which, score=round(float(score), 4) if np.isfinite(score) else None)
        if transform is None:
            summary["reason"] = f"{what}: {fit.reason}; no top-face frame either"
        return transform, summary

    def _slot_transforms(self, scene: Scene, demo: Demonstration, object_mask: np.ndarray, slot_masks: list, reid: Any,
                         views: dict[str, Any]) -> list[tuple[np.ndarray | None, dict[str, Any]]]:
        """``T^{S_i}_{H→R}`` per slot: the registered tray moved from the demonstrated slot onto slot i, or
        (without a tray registration) a keypoint fit on the slot's surroundings."""
        from slerp.tabletop import tray_top_height

        out: list[tuple[np.ndarray | None, dict[str, Any]]] = []
        tray = None if reid is None else reid.tray_transform
        if tray is not None:
            robot = views["robot"].tabletop
            centres = [_slot_centre(robot, mask, tray_top_height(robot)) for mask, _ in slot_masks]
            for index, centre in enumerate(centres):
                if centre is None or centres[0] is None:
                    out.append((None, {"reason": f"slot {index}: no depth under the slot"}))
                    continue
                moved = tray.copy()
                moved[:3, 3] += centre - centres[0]
                out.append((moved, {"chosen": "tray registration", "offset_m": [round(float(v), 5) for v in centre - centres[0]]}))
            return out
        not_obj_h1 = ~dilate_mask(demo.object_mask, 3)
        not_obj_r = ~dilate_mask(object_mask, 3)
        for index, (mask, _) in enumerate(slot_masks):
            fit = self._fit(scene, "human_start", not_obj_h1, "robot", not_obj_r, demo.slot_mask, mask,
                            f"slot {index} human->robot", 10 + index)
            out.append((fit.transform, fit_summary(fit)))
        return out

    def demonstrate(self, scene: Scene, human_slot_mask: np.ndarray | None = None, human_object_mask: np.ndarray | None = None,
                    human_end_object_mask: np.ndarray | None = None,
                    lap: Any = None) -> tuple[Demonstration, dict[str, Any], list[str], Any]:
        """The demonstration stage alone: (demonstration, the analysed views, frames whose depth was estimated, video summary)."""
        lap = lap or (lambda name: None)
        estimated = self._fill_depth(scene)
        lap("depth")
        views = self._tabletops(scene)
        lap("tabletop")
        if human_slot_mask is None and self.slotnet is None and not self.cfg.demo.slot_from_depth:
            raise UserError("no slot mask for human_start: give --checkpoint (Slot-Net) or --human-slot-mask")
        demo = build_demonstration(scene.images["human_start"], scene.images["human_end"], self.cfg, human_slot_mask,
                                   human_object_mask, human_end_object_mask, self.slotnet,
                                   (scene.depths["human_start"], scene.depths["human_end"]),  # type: ignore[arg-type]
                                   (views["human_start"].tabletop, views["human_end"].tabletop),
                                   video=scene.extra.get("video_choice"))
        video = video_summary(scene, demo, self.cfg)
        lap("demonstration")
        return demo, views, estimated, video

    def place(self, scene: Scene, human_slot_mask: np.ndarray | None = None, human_object_mask: np.ndarray | None = None,
              human_end_object_mask: np.ndarray | None = None, robot_object_mask: np.ndarray | None = None,
              robot_slot_mask: np.ndarray | None = None) -> Placement:
        timings: dict[str, float] = {}
        notes: list[str] = []
        clock = time.perf_counter()

        def lap(name: str) -> None:
            nonlocal clock
            now = time.perf_counter()
            timings[name] = round(now - clock, 4)
            clock = now

        demo, views, estimated, video = self.demonstrate(scene, human_slot_mask, human_object_mask, human_end_object_mask, lap)
        object_mask, object_score, slot_masks, reid = self._reidentify(scene, demo, views, robot_object_mask, robot_slot_mask, notes)
        lap("reid")
        fit_rh, summary_rh = self._object_transform(scene, views, "robot", object_mask, "human_start", demo.object_mask,
                                                    "object robot->human", 1)
        fit_h, summary_h = self._object_transform(scene, views, "human_start", demo.object_mask, "human_end",
                                                  demo.end_object_mask, "object human_start->human_end", 2)
        lap("object_transforms")
        slots: list[SlotPlacement] = []
        slot_fits = self._slot_transforms(scene, demo, object_mask, slot_masks, reid, views)
        for (mask, score), (fit_s, summary_s) in zip(slot_masks, slot_fits, strict=True):
            fits = {"object_robot_to_human": summary_rh, "object_human": summary_h, "slot_human_to_robot": summary_s}
            if not mask.any():
                slots.append(SlotPlacement(mask, float(score), None, 0, "the slot was not found in the robot view", fits))
                continue
            failed = [str(f.get("reason")) for t, f in ((fit_rh, summary_rh), (fit_h, summary_h), (fit_s, summary_s)) if t is None]
            transform = None if failed else chain_placement(fit_s, fit_h, fit_rh)  # type: ignore[arg-type]
            slots.append(SlotPlacement(mask, float(score), transform, int(summary_s.get("inliers", 0) or 0),
                                       "; ".join(failed) or None, fits))
        tray = tray_turn_report(views, demo, reid, [mask for mask, _ in slot_masks])
        if tray is not None and tray["ambiguous"]:
            where = (f"slot(s) {tray['symmetric_alternatives']}" if tray["symmetric_alternatives"]
                     else "a slot not among those found")
            notes.append(f"tray: its turn cannot be told apart from {len(tray['alternatives'])} other turn(s); the demonstrated "
                         f"slot may be {where} instead")
        lap("slot_transforms")
        if estimated:
            notes.append(f"depth of {', '.join(estimated)} estimated by {self.backends['depth']}: its scale is estimated, not measured")
        notes.extend(f"demo {n}" for n in demo.notes)
        reasons = [*self.reasons, self.depth_reason]
        return Placement(object_mask, object_score, slots, demo, dict(self.backends), reasons, self.models(),
                         estimated, notes, timings, video, tray)


def tray_turn_report(views: dict[str, Any], demo: Demonstration, reid: Any, slot_masks: list[np.ndarray]) -> dict[str, Any] | None:
    """The tray registration's turn, as ``reid`` scored it (:func:`slerp.registration.fixture_turns` plus the boxes
    standing in it, ``reid.tray_turns``): ``confidence`` is the chosen turn's margin over the best other turn,
    ``ambiguous`` when another turn is within ``AMBIGUOUS_MARGIN``; ``symmetric_alternatives`` are the indices of
    the slots (of ``result.json``'s list) that those turns carry the demonstrated slot onto. None without a tray
    registration."""
    from slerp.geometry import apply_transform, lift_mask, projected_mask
    from slerp.registration import turn_confidence

    human, robot = views.get("human_start"), views.get("robot")
    if reid is None or reid.tray_transform is None or not reid.tray_turns or human is None or robot is None:
        return None
    chosen_transform, scored_turns = reid.tray_transform, reid.tray_turns
    scored = [(t.score + bonus, t) for bonus, t in scored_turns]
    chosen = next((k for k, (_, t) in enumerate(scored) if np.allclose(t.transform, chosen_transform, atol=1e-9)), None)
    if chosen is None:
        return None
    # how sure: the tray's own cues, the table and the boxes standing in it (not the viewer tie-break)
    margin, close = turn_confidence([(t.cues + bonus, t.transform) for bonus, t in scored_turns], chosen)
    slot_points = lift_mask(demo.slot_mask, human.tabletop.depth, human.tabletop.intrinsics)
    alternatives, slots = [], []
    for k in close:
        carried = projected_mask(apply_transform(scored[k][1].transform, slot_points), robot.tabletop.intrinsics, robot.gray.shape)
        overlaps = [int((carried & mask).sum()) for mask in slot_masks]
        slot = int(np.argmax(overlaps)) if overlaps and max(overlaps) > 0 else None
        alternatives.append({"hypothesis": scored[k][1].name, "score": round(scored[k][0], 4), "slot": slot, **scored[k][1].parts})
        if slot is not None and slot != 0 and slot not in slots:
            slots.append(slot)
    return {"hypothesis": scored[chosen][1].name, "score": round(scored[chosen][0], 4), **scored[chosen][1].parts,
            "confidence": None if margin is None else round(margin, 4), "ambiguous": bool(close),
            "alternatives": alternatives, "symmetric_alternatives": slots}


def video_summary(scene: Scene, demo: Demonstration, cfg: Any) -> dict[str, Any] | None:
    """The chosen frames of the human video and when the object left and arrived (None without a video)."""
    from slerp.video_demo import follow_object

    choice = scene.extra.get("video_choice")
    if choice is None:
        return None
    track = demo.track
    if track is not None and track.consistent is not None:  # the classical tracker followed these very masks
        followed = {"left_frame": track.left_frame, "arrived_frame": track.arrived_frame, "consistent": track.consistent}
    else:
        followed = follow_object(choice.video.grays, choice.video.depths, choice, demo.object_mask, demo.end_object_mask, cfg)
    return {"path": scene.extra.get("video_path"), "frames": choice.frames, "start_frame": choice.start_frame,
            "end_frame": choice.end_frame, **followed}


def _slot_centre(table: Any, mask: np.ndarray, top_m: float) -> np.ndarray | None:
    """The mean of the slot's points dropped onto the tray top (metres, camera frame)."""
    points = table.points[mask & table.valid].astype(np.float64)
    if len(points) == 0:
        return None
    return table.plane.drop(points, top_m).mean(axis=0)


def _in_mask(points: np.ndarray, mask: np.ndarray) -> np.ndarray:
    cols = np.clip(np.rint(points[:, 0]).astype(np.int64), 0, mask.shape[1] - 1)
    rows = np.clip(np.rint(points[:, 1]).astype(np.int64), 0, mask.shape[0] - 1)
    return mask[rows, cols]


def _erode(mask: np.ndarray, radius: int) -> np.ndarray:
    if radius <= 0 or not mask.any():
        return mask
    return ~dilate_mask(~mask, radius)


def robot_object_points(placement: Placement, scene: Scene) -> np.ndarray:
    """The predicted robot object mask lifted with the robot depth: (N, 3) metres."""
    from slerp.geometry import lift_mask

    depth = scene.depths["robot"]
    assert depth is not None
    return lift_mask(placement.robot_object_mask, depth, scene.camera("robot"))
