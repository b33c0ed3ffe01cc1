"""The demonstration's masks (cast shadows, the seat footprint), the reduced human video and its trackers
(classical, and a tiny random-weight Sam2VideoModel), and the geometric re-identification's per-scene helpers."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tests.slerp.synthetic_tabletop as synth
from slerp.demonstration import build_demonstration, object_masks, seat_footprint
from slerp.geometry import Intrinsics
from slerp.place import DEFAULTS
from slerp.scene import load_scene
from slerp.tabletop import Tabletop, build_tabletop
from slotnet.config import load_config
from tests.slerp.test_slerp_learned import tiny_sam2_video

K = Intrinsics(150.0, 150.0, synth.W / 2, synth.H / 2)
TALL = synth.Box(np.array([-0.02, -0.02, 0.0]), np.array([0.02, 0.02, 0.08]), (40, 160, 60), synth.planar_pose(0.0, 0.0, 20.0), 1)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / float((a | b).sum())


def oblique_pair() -> tuple[dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], dict[str, Tabletop]]:
    """A bare table, then a tall box standing on it, seen 45 degrees off vertical: {frame: (depth, labels, rgb)}, tabletops."""
    camera = synth.camera_pose(np.array([0.0, -0.35, 0.35]), np.array([0.0, 0.0, 0.0]))
    frames = {"start": synth.ray_cast([], camera, K), "end": synth.ray_cast([TALL], camera, K)}
    tables = {}
    for name, (depth, _, _) in frames.items():
        table = build_tabletop(depth.astype(np.float32), K, 0)
        assert table is not None
        tables[name] = table
    return frames, tables


def base_mask() -> np.ndarray:
    """The image of the tall box's base on the table (its true footprint)."""
    camera = synth.camera_pose(np.array([0.0, -0.35, 0.35]), np.array([0.0, 0.0, 0.0]))
    flat = synth.Box(TALL.lo, np.array([TALL.hi[0], TALL.hi[1], 0.0005]), TALL.color, TALL.pose, 1)
    return synth.ray_cast([flat], camera, K)[1] == 1


def test_the_seat_footprint_drops_the_end_frames_points_onto_the_table() -> None:
    frames, tables = oblique_pair()
    end_object = frames["end"][1] == 1
    truth = base_mask()
    from_end = seat_footprint(tables["start"], end_object, tables["end"])
    from_start = seat_footprint(tables["start"], end_object)  # the start frame sees the table behind the box
    assert iou(from_end, truth) > 0.7
    assert iou(from_start, truth) < 0.5  # about the box's whole silhouette, not its base


def test_a_cast_shadow_does_not_grow_the_end_object() -> None:
    frames, tables = oblique_pair()
    depth_s, _, rgb_s = frames["start"]
    depth_e, labels_e, rgb_e = frames["end"]
    box = labels_e == 1
    ys, xs = np.nonzero(box)
    shadow = np.zeros(box.shape, bool)  # the table beside the box, darker by one factor in every channel
    shadow[ys.max() - 12:ys.max() + 1, xs.max() + 1:xs.max() + 9] = True
    shadow &= ~box
    rgb_e = rgb_e.copy()
    rgb_e[shadow] = (rgb_e[shadow] * 0.55).astype(np.uint8)
    cfg = load_config(DEFAULTS)
    args = (rgb_s, rgb_e, depth_s.astype(np.float32), depth_e.astype(np.float32), tables["start"], tables["end"])
    _, end_object = object_masks(*args, cfg)
    assert iou(end_object, box) > 0.9 and not (end_object & shadow).any()
    # the shadow sits on the table (3 mm above it would not be "standing"): raise it so that only the shadow test keeps it out
    lifted = Tabletop(**{**tables["end"].__dict__, "height": np.where(shadow, 0.01, tables["end"].height).astype(np.float32)})
    args = (*args[:5], lifted)
    _, kept_out = object_masks(*args, cfg)
    _, grown = object_masks(*args, load_config(DEFAULTS, None, ["demo.shadow_flat_m=0.0"]))
    share = lambda mask: float((mask & shadow).sum()) / float(shadow.sum())  # noqa: E731
    assert share(kept_out) < 0.2 and share(grown) > 0.5  # the closing at the box's edge may take a sliver


@pytest.fixture(scope="module")
def video_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("video") / "scene"
    synth.write_scene(folder, slot_index=1, seed=0, video=True)
    return folder


def test_the_video_is_reduced_once_and_its_full_frames_are_not_kept(video_scene: Path) -> None:
    from slerp.video_demo import follow_object, small_frames
    from slotnet.video import read_depth_folder, read_video_frames

    cfg = load_config(DEFAULTS)
    scene = load_scene(video_scene, human_source="video", video_cfg=cfg)
    choice = scene.extra["video_choice"]
    assert choice.video is not None and choice.video.shape == (synth.H, synth.W)
    assert all(g.shape == (synth.H // 4, synth.W // 4) for g in choice.video.grays)
    assert all(f.shape == (synth.H // 2, synth.W // 2, 3) for f in choice.video.rgb)
    full = [v for v in scene.extra.values() if isinstance(v, list) and v and getattr(v[0], "shape", (0,))[:2] == (synth.H, synth.W)]
    assert not full
    frames = read_video_frames(video_scene / "human.mp4")
    grays, depths = small_frames(frames, read_depth_folder(video_scene / "human_depth", len(frames), frames[0].shape[:2], "video"))
    assert all(np.array_equal(a, b) for a, b in zip(grays, choice.video.grays, strict=True))
    start = np.zeros((synth.H, synth.W), bool)
    start[40:60, 60:90] = True
    end = np.roll(start, 30, axis=1)
    assert follow_object(grays, depths, choice, start, end, cfg) == follow_object(
        choice.video.grays, choice.video.depths, choice, start, end, cfg)


def demonstrate_with_video(folder: Path, overrides: list[str]) -> object:
    from slerp.place import Placer

    cfg = load_config(DEFAULTS, None, overrides)
    scene = load_scene(folder, human_source="video", video_cfg=cfg)
    views = Placer(cfg)._tabletops(scene)
    return build_demonstration(scene.images["human_start"], scene.images["human_end"], cfg, None, None, None, None,
                               (scene.depths["human_start"], scene.depths["human_end"]),  # type: ignore[arg-type]
                               (views["human_start"].tabletop, views["human_end"].tabletop), video=scene.extra["video_choice"])


def test_auto_tracks_classically_without_weights_and_says_so(video_scene: Path) -> None:
    from slerp.track import TRACK

    cfg = load_config(DEFAULTS)
    name, reason = TRACK.resolve("auto", cfg)
    assert name == "classical" and "sam2 unavailable: track.model is not set" in reason
    demo = demonstrate_with_video(video_scene, [])
    assert demo.sources["end_object_mask"] == "depth"  # the classical tracker gives no mask of its own
    assert any(n.startswith("track: auto -> classical") for n in demo.notes)
    assert demo.track is not None and demo.track.end_mask is None
    assert demo.track.left_frame is not None and demo.track.left_frame <= demo.track.arrived_frame


def test_the_video_summary_reuses_the_classical_track_and_equals_a_fresh_follow(video_scene: Path) -> None:
    from slerp.place import video_summary
    from slerp.video_demo import follow_object

    cfg = load_config(DEFAULTS)
    scene = load_scene(video_scene, human_source="video", video_cfg=cfg)
    demo = demonstrate_with_video(video_scene, [])
    choice = scene.extra["video_choice"]
    fresh = follow_object(choice.video.grays, choice.video.depths, choice, demo.object_mask, demo.end_object_mask, cfg)
    summary = video_summary(scene, demo, cfg)
    assert summary is not None and {k: summary[k] for k in fresh} == fresh
    assert demo.track.consistent == fresh["consistent"]


def test_frame_indices_span_the_start_to_the_end_frame() -> None:
    from slerp.track.sam2 import frame_indices

    assert frame_indices(0, 28, 8) == [0, 4, 8, 12, 16, 20, 24, 28]
    assert frame_indices(3, 6, 8) == [3, 4, 5, 6]
    assert frame_indices(5, 5, 8) == [5]


def test_sam2_tracks_the_start_object_to_the_end_frame(video_scene: Path, tmp_path: Path) -> None:
    from slerp.track import TRACK

    model = tiny_sam2_video(tmp_path / "sam2", seed=2)  # random weights: this seed's object score is over 0.5, its mask not empty
    name, _ = TRACK.resolve("auto", load_config(DEFAULTS, None, [f"track.model={model}"]))
    assert name == "sam2"
    used = demonstrate_with_video(video_scene, [f"track.model={model}", "track.min_score=0.0"])
    assert used.sources["end_object_mask"] == "sam2" and used.track is not None
    assert used.end_object_mask is used.track.end_mask and used.end_object_mask.shape == (synth.H, synth.W)
    assert 0.0 <= used.track.score <= 1.0 and any(n.startswith("track sam2: frames 0..") for n in used.notes)
    refused = demonstrate_with_video(video_scene, [f"track.model={model}", "track.min_score=1.01"])
    assert refused.sources["end_object_mask"] == "depth" and refused.track.end_mask is None
    assert any("not used" in n for n in refused.notes)


def test_empty_in_depth_counts_what_stands_above_the_tray_top() -> None:
    from slerp.reid.geometric import empty_in_depth

    frames, tables = oblique_pair()
    table = tables["end"]
    box = frames["end"][1] == 1
    bare = np.zeros_like(box)
    bare[5:20, 5:30] = True
    assert not empty_in_depth(table, box) and empty_in_depth(table, bare & ~box)
    # a cavity-style test: anything above half a 3 mm gap below the top counts, so the bare table is "occupied" at -5 mm
    assert not empty_in_depth(table, bare & ~box, -0.005, 0.15)
    assert not empty_in_depth(table, np.zeros_like(box))


def test_a_spread_colour_histogram_overlaps_a_shifted_hue() -> None:
    import cv2

    from slerp.reid.geometric import hue_saturation_histogram

    def patch(hue: int) -> np.ndarray:
        hsv = np.full((8, 8, 3), (hue, 200, 200), np.uint8)
        return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)

    mask = np.ones((8, 8), bool)
    a, b = (hue_saturation_histogram(patch(h), mask) for h in (44, 56))  # one 10-degree hue bin apart
    assert cv2.compareHist(a, b, cv2.HISTCMP_INTERSECT) == pytest.approx(0.0, abs=1e-6)
    a, b = (hue_saturation_histogram(patch(h), mask, 1) for h in (44, 56))
    assert cv2.compareHist(a, b, cv2.HISTCMP_INTERSECT) == pytest.approx(0.5, abs=0.05)


def test_occupant_check_counts_the_boxes_a_turn_carries_onto_robot_boxes() -> None:
    from slerp.geometry import make_transform
    from slerp.reid.occupants import OccupantCheck

    check = OccupantCheck.__new__(OccupantCheck)  # the per-scene parts, set by hand
    check.centres = np.array([[0.0, 0.0, 0.5], [0.1, 0.0, 0.5]])  # two human boxes, 10 cm apart
    check.intrinsics = K
    check.target = np.zeros((synth.H, synth.W), bool)
    check.target[55:66, 75:86] = True  # one robot box, around the image centre (where the first human box projects)
    assert check.agreement(np.eye(4)) == 0.5
    assert check.agreement(make_transform(np.eye(3), np.array([-0.1, 0.0, 0.0]))) == 0.5  # the second lands there instead
    assert check.agreement(make_transform(np.eye(3), np.array([0.0, 0.0, -1.0]))) == 0.0  # behind the camera
    check.centres = np.zeros((0, 3))
    assert check.agreement(np.eye(4)) == 0.0
