"""The ``canvas.*`` keys, typed and range-checked (defaults: datagen/defaults.yaml only).

    settings = CanvasSettings.from_config(cfg)   # once per process; cfg: the datagen config
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from datagen.defaults import config_section
from slotnet.errors import UserError
from slotnet.sections import build_section, setting

STYLES = ("removal", "video")
VIDEO_WHERE = ("table", "placement", "other_slot", "frame_edge")  # canvas.video_where keys


@dataclass(frozen=True)
class PlacementSettings:
    """Where and how large the object-centric crop lands (:func:`datagen.canvas.sample_transform`)."""

    size: int = setting(lo=16)
    scale: tuple[float, float] = setting(lo=0.0, hi=1.0, lo_open=True, pair=True)
    fill: tuple[float, float] | None = setting(lo=0.0, hi=1.0, lo_open=True, pair=True, nullable=True)
    rotation_deg: float = setting(lo=0.0)
    margin: float = setting(lo=0.0, hi=0.5, hi_open=True)


@dataclass(frozen=True)
class StyleSettings:
    """The pair style (removal / video) and the clutter on the free table."""

    video_fraction: float = setting(lo=0.0, hi=1.0)
    # where the pick object lies in a video-style START (relative weights; see place_pick_object_in_start)
    video_where: dict[str, float] = setting(keys=VIDEO_WHERE, lo=0.0, hi=1.0)
    clutter_copies: tuple[int, int] = setting(lo=0, hi=16, pair=True)
    clutter_placements: tuple[int, int] = setting(lo=0, hi=4, pair=True)


@dataclass(frozen=True)
class LightSettings:
    """The scene's light, the same on START and END."""

    light_gradient: float = setting(lo=0.0, hi=1.0, hi_open=True)
    shadow_prob: float = setting(lo=0.0, hi=1.0)
    glare_prob: float = setting(lo=0.0, hi=1.0)
    defocus_prob: float = setting(lo=0.0, hi=1.0)
    defocus_max: float = setting(lo=0.0, hi=0.05)  # fraction of the canvas side


@dataclass(frozen=True)
class CameraSettings:
    """The camera, drawn per frame: motion blur and the photometric jitter."""

    motion_blur_prob: float = setting(lo=0.0, hi=1.0)
    motion_blur_max: float = setting(lo=0.0, hi=0.2)  # fraction of the canvas side
    photometric_jitter: bool = setting()
    jitter_exposure: float = setting(lo=0.0, hi=1.0, hi_open=True)
    jitter_white_balance: float = setting(lo=0.0, hi=1.0, hi_open=True)
    jitter_noise: float = setting(lo=0.0, hi=64.0)  # grey levels
    jitter_jpeg: tuple[int, int] = setting(lo=1, hi=100, pair=True)


@dataclass(frozen=True)
class CanvasSettings:
    """Every ``canvas.*`` key, in four groups."""

    placement: PlacementSettings
    style: StyleSettings
    light: LightSettings
    camera: CameraSettings

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any] | None) -> "CanvasSettings":
        """From a datagen config (its ``canvas`` section over the defaults' one, so a partial config
        works); one-line :class:`UserError` naming the key on a bad value."""
        section = config_section(cfg, "canvas")
        style = build_section(StyleSettings, section, "canvas")
        if style.video_fraction > 0 and not sum(style.video_where.values()) > 0:
            raise UserError(f"config: canvas.video_where must be a mapping with at least one weight > 0 "
                            f"(or canvas.video_fraction 0), got {style.video_where!r}")
        return cls(build_section(PlacementSettings, section, "canvas"), style,
                   build_section(LightSettings, section, "canvas"), build_section(CameraSettings, section, "canvas"))
