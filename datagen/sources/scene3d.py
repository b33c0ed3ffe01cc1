"""A Slot-Net source from the 3-D tabletop renderer (:mod:`datagen.scene3d`): full RGB frames of a tray
with identical slots seen in perspective (up to 50 deg off vertical), one pair per source.

    src = Scene3DSource(cfg)                  # cfg.num_sources, cfg.source.size (square frames of that side)
    image = src.load("egg in egg carton", "egg_in_egg_carton_3d_0002", seed)

END is the frame with the pick object in the demonstrated slot; the slot's START is the frame before
the person moved it: the slot empty, the object at its place on the table, the camera nudged (up to
1.5 deg, 4 mm) and the light changed (direction, exposure, white balance), each with its own sensor
noise, so START and END differ everywhere, as two frames of a real video do. ``slot_mask`` is the
empty slot on START, ``object_mask`` the object on END. Other slots may hold other objects.

With ``source.scene3d_fill`` [lo, hi] the camera is framed as ``canvas.fill`` frames the 2-D sources: the
bounding box of the tray and the object's start place (projected) covers a drawn share of the frame area,
at a drawn place. The zoom is a change of the intrinsics (focal length and principal point, the same for
START and END), so the framed frames are rendered at full resolution and stay pixel-aligned with their
masks; without it the frame is the whole camera view (slots ~0.4 % of it).

The frame is the whole picture (``foreground_alpha`` all ones, as a photo crop). The canvas stage's 2-D
placement (scale, rotation, an outpainted background around it) suits object-centric crops, not a
camera frame: it would show the frame as a small turned picture on another table. So this source
renders square frames and ``configs/datagen_scene3d.yaml`` sets the canvas to the frame (same size,
scale 1, no rotation, no margin) and ``canvas.video_fraction=0`` (START already shows the pick object on
the table; a video-style canvas would paste a second copy). The per-frame camera effects of the
canvas (photometric jitter, blur, light gradient) still apply. The task picks the tray kind:
``flat_seat`` tasks get flat seats, others cavities.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from datagen.defaults import config_section
from datagen.scene3d.camera import PinholeCamera
from datagen.scene3d.layout import SceneSpec, Variation, needed_points, sample_scene
from datagen.scene3d.sensor import DEFAULT_COLOR
from datagen.scene3d.views import demonstration_pair
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from datagen.tasks import get_task
from slotnet.config import get_setting
from slotnet.errors import SampleError
from slotnet.sections import build_section, setting

DEFAULT_SIZE = 384
DEFAULT_NUM_SOURCES = 8
CAMERA_TURN_DEG = 1.5
CAMERA_SHIFT_M = 0.004
MIN_SLOT_PIXELS = 20
ONE_VIEW = Variation(new_viewpoint=False, new_table=False, new_occupancy=False)
FRAMING_STREAM = 3  # second entropy word of the framing draw (1: camera nudge, 2: sensor noise)
START_STREAM = 4  # ... of the start-place draw (the object in another slot at the start)


@dataclass(frozen=True)
class Scene3DFraming:
    """``source.scene3d_fill``: the share of the frame area the tray + start-place box covers, or None (whole
    frame); ``source.scene3d_start_in_slot``: the share of pairs whose object starts in another empty slot."""

    fill: tuple[float, float] | None = setting(lo=0.0, hi=1.0, lo_open=True, pair=True, nullable=True, key="scene3d_fill")
    start_in_slot: float = setting(lo=0.0, hi=1.0, key="scene3d_start_in_slot")

    @classmethod
    def from_config(cls, cfg: Any) -> "Scene3DFraming":
        return build_section(cls, config_section(cfg, "source"), "source")


def region_box(spec: SceneSpec, camera: PinholeCamera) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) pixel box of the tray outline and the pick object at its start, seen by ``camera``."""
    view = spec.human
    pixels, _ = camera.project(needed_points(spec.tray, view.tray_pose, [(spec.obj, view.object_pose)]))
    return (float(pixels[:, 0].min()), float(pixels[:, 1].min()), float(pixels[:, 0].max()), float(pixels[:, 1].max()))


def framed_camera(camera: PinholeCamera, window: tuple[float, float, float], side: int) -> PinholeCamera:
    """``camera`` zoomed to the square ``window`` (x0, y0, width in its pixels), rendered ``side`` px square.

    A pixel u' of the new frame sees what the continuous position x0 + (u' + 0.5) * width / side - 0.5
    of the old one sees (pixel centres at integers), so an integer window at width == side is exactly
    the old frame's sub-array."""
    x0, y0, width = window
    k = side / width
    return PinholeCamera(camera.fx * k, camera.fy * k, (camera.cx + 0.5 - x0) * k - 0.5, (camera.cy + 0.5 - y0) * k - 0.5,
                         side, side, camera.camera_to_world)


def draw_window(box: tuple[float, float, float, float], fill: tuple[float, float], rng: np.random.Generator) -> tuple[float, float, float]:
    """A square window (x0, y0, width) in which ``box`` covers a drawn share in [lo, hi] of the area (less when the
    box is too long for that share: the window is at least the box's long side), the box at a drawn place inside."""
    bw, bh = max(box[2] - box[0], 1.0), max(box[3] - box[1], 1.0)
    lo, hi = fill
    share = float(rng.uniform(lo, hi)) if hi > lo else lo
    width = max(math.sqrt(bw * bh / share), bw, bh)
    x0 = box[0] - float(rng.uniform(0.0, width - bw))
    y0 = box[1] - float(rng.uniform(0.0, width - bh))
    return x0, y0, width


class Scene3DSource:
    """Renders ``num_sources`` start/end frame pairs per task with the 3-D ray caster."""

    name: ClassVar[str] = "scene3d"
    priority: ClassVar[int] = 5
    auto: ClassVar[bool] = False  # only when named: ``auto`` keeps the procedural renderer
    oracle: ClassVar[bool] = True  # the slot carries its true start frame

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "embedded 3-D ray caster (always available)"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg
        self.size = int(get_setting(cfg, "source.size", DEFAULT_SIZE))
        self.num_sources = int(get_setting(cfg, "num_sources", DEFAULT_NUM_SOURCES))
        self.framing = Scene3DFraming.from_config(cfg)

    def source_ids(self, task: str) -> list[str]:
        """``{slug}_3d_{i:04d}`` for i < num_sources (sorted, no dots)."""
        return [self.source_id(task, i) for i in range(self.num_sources)]

    def source_id(self, task: str, index: int) -> str:
        """Item ``index`` of ``task``: ``{slug}_3d_{index:04d}``."""
        return f"{get_task(task).slug}_3d_{index:04d}"

    def load(self, task: str, source_id: str, seed: int) -> ObjectCentricImage:
        spec_task = get_task(task)
        prefix = f"{spec_task.slug}_3d_"
        if not source_id.startswith(prefix) or not source_id[len(prefix):].isdigit():
            raise SampleError(f"source {source_id!r} is not a scene3d source of task {spec_task.name!r} (expected {prefix}NNNN)")
        width = height = self.size
        kind = "seats" if spec_task.family == "flat_seat" else "cavity"
        try:
            spec = sample_scene(int(seed), ONE_VIEW, image_size=(height, width), tray_kind=kind)
            spec, start_slot = self.started_in_slot(spec, int(seed))
            spec, window = self.framed(spec, int(seed))
            pair = demonstration_pair(spec, np.random.default_rng([int(seed), 1]), CAMERA_TURN_DEG, CAMERA_SHIFT_M)
        except RuntimeError as err:  # no layout / camera found for this draw
            raise SampleError(f"source {source_id}: 3-D scene failed ({err})") from err
        if pair.slot_mask.sum() < MIN_SLOT_PIXELS or pair.object_mask.sum() < MIN_SLOT_PIXELS:
            raise SampleError(f"source {source_id}: the slot or the placed object is hardly visible")
        noise = np.random.default_rng([int(seed), 2])
        end = DEFAULT_COLOR.measure(pair.end.rgb, noise)
        start = DEFAULT_COLOR.measure(pair.start.rgb, noise)
        slot = SlotAnnotation(slot_id=int(spec.demo_slot), slot_mask=pair.slot_mask, object_mask=pair.object_mask,
                              start_image=start, object_name=f"{spec.obj.kind}")
        params: dict[str, Any] = {
            "source_id": source_id, "renderer": "scene3d", "object": spec.obj.metadata(),
            "tray": {"kind": spec.tray.kind, "slot_shape": spec.tray.shape, "slots": spec.tray.n_slots},
            "occupied_slots": spec.human.occupied, "camera": spec.human.camera_params, "offered_slots": [int(spec.demo_slot)],
            "framing": None if window is None else [round(v, 3) for v in window],
            "start_place": "table" if start_slot is None else f"slot {start_slot}",
        }
        return ObjectCentricImage(source_id=source_id, task=spec_task.name, end_image=end,
                                  foreground_alpha=np.ones((height, width), np.float32), slots=[slot], params=params)

    def started_in_slot(self, spec: SceneSpec, seed: int) -> tuple[SceneSpec, int | None]:
        """With probability ``scene3d_start_in_slot``, ``spec`` with the pick object starting in another empty slot
        of the tray (the hard video case: both changed places look like slots), and that slot; else unchanged
        and None. Draws nothing when the share is 0 (the scenes of other configs stay as they are)."""
        if self.framing.start_in_slot <= 0:
            return spec, None
        rng = np.random.default_rng([seed, START_STREAM])
        free = [k for k in range(spec.tray.n_slots) if k != spec.demo_slot and k not in spec.human.occupied]
        if not free or rng.random() >= self.framing.start_in_slot:
            return spec, None
        slot = int(free[int(rng.integers(0, len(free)))])
        human = dataclasses.replace(spec.human, object_pose=spec.placed_pose(spec.human, slot))
        return dataclasses.replace(spec, human=human), slot

    def framed(self, spec: SceneSpec, seed: int) -> tuple[SceneSpec, tuple[float, float, float] | None]:
        """``spec`` with its human camera zoomed by ``source.scene3d_fill``, and the window (x0, y0, width) in
        the unframed frame's pixels; unchanged and None when it is null."""
        if self.framing.fill is None:
            return spec, None
        camera = spec.human.camera
        window = draw_window(region_box(spec, camera), self.framing.fill, np.random.default_rng([seed, FRAMING_STREAM]))
        human = dataclasses.replace(spec.human, camera=framed_camera(camera, window, self.size))
        return dataclasses.replace(spec, human=human), window


BACKEND = Scene3DSource
