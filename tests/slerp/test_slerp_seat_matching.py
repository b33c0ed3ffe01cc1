"""Flat seats across two views: the human seat's colour finds the robot's seats under another light, stray
patches of the colour are no seats, a seat partly in shadow or raised is found whole, a layout keeps its pads, a low board is
the tray and a wide hole in the depth is none, and the whole placement lands in the demonstrated seat."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

import slerp.seats as seats_module
import tests.slerp.synthetic_tabletop as synth
from slerp.geometry import Intrinsics
from slerp.place import DEFAULTS, Placer
from slerp.reid.geometric import HumanSeat, in_full
from slerp.scene import load_scene
from slerp.seats import SlotShape, lab_image, pad_cluster, pads_within, seat_colour, seat_regions, slot_shape, tray_top_mask
from slerp.tabletop import Tabletop, build_tabletop, cavities
from slotnet.config import load_config
from slotnet.imageio import read_mask


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(float((a | b).sum()), 1.0)


@pytest.fixture(scope="module")
def darker_robot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A seat tray (2 x 3 blue seats) whose robot view is lit half as brightly as the human's."""
    folder = tmp_path_factory.mktemp("seats") / "darker"
    synth.write_scene(folder, slot_index=1, seed=0, seats=True, noise=True)
    for name in ("robot", "robot_end"):
        image = cv2.imread(str(folder / f"{name}.jpg"))
        cv2.imwrite(str(folder / f"{name}.jpg"), (image * 0.5).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 95])
    return folder


def test_seats_are_found_by_the_human_colour_under_a_darker_light(darker_robot: Path) -> None:
    gt = json.loads((darker_robot / "gt.json").read_text())
    scene = load_scene(darker_robot)
    placer = Placer(load_config(DEFAULTS))
    views = placer._tabletops(scene)
    human, robot = views["human_start"], views["robot"]
    human_slot = read_mask(darker_robot / gt["human_masks"]["slot_mask"], scene.shape("human_start"))
    object_mask = read_mask(darker_robot / gt["robot_object_mask"], scene.shape("robot"))
    truth = [read_mask(darker_robot / m, scene.shape("robot")) for m in gt["robot_slot_masks"]]
    seats = placer.stages["reid"].human_seats(human, human_slot, robot)
    assert len(seats[0].pads) == 6  # the human view's own seats of the slot's colour and shape
    found = seats[0].in_robot(robot.tabletop, object_mask)
    assert len(found) == 6
    assert min(max(iou(f, t) for f in found) for t in truth) > 0.5  # every robot seat, one found region each
    # the human colour taken as it is, within the same Lab distance, finds none of them
    colour = seat_colour(lab_image(human.balanced), tray_top_mask(human.tabletop, 0.005), human_slot)
    assert colour is not None
    assert seat_regions(lab_image(robot.balanced), robot.tabletop, None, colour=colour) == []


def test_place_lands_in_the_demonstrated_seat_under_a_darker_light(darker_robot: Path, tmp_path: Path) -> None:
    gt = json.loads((darker_robot / "gt.json").read_text())
    scene = load_scene(darker_robot)
    masks = {key: read_mask(darker_robot / gt["human_masks"][name], scene.shape("human_start"))
             for key, name in (("human_slot_mask", "slot_mask"), ("human_object_mask", "object_mask"),
                               ("human_end_object_mask", "end_object_mask"))}
    placement = Placer(load_config(DEFAULTS)).place(scene, **masks)
    truth = read_mask(darker_robot / gt["robot_slot_masks"][0], scene.shape("robot"))
    assert iou(placement.slots[0].mask, truth) > 0.5
    assert any("of the slot's colour" in note for note in placement.notes)


def test_a_seat_shape_admits_pads_and_not_stripes() -> None:
    slot = SlotShape(0.004, 1.2)
    assert slot.admits(SlotShape(0.0035, 1.4))  # a pad, part of it hidden
    assert not slot.admits(SlotShape(0.004, 5.0))  # a stripe of the table's texture of the same area
    assert not slot.admits(SlotShape(0.012, 1.2))  # three pads merged, or a patch of the table
    assert not slot.admits(SlotShape(0.001, 1.2))  # a fleck


class FlatTable:
    """A stand-in tabletop for the layout functions: 1 mm pixels on the table plane, every pixel valid."""

    def __init__(self, shape: tuple[int, int]) -> None:
        self.valid = np.ones(shape, bool)

    def plane_coordinates(self, mask: np.ndarray) -> np.ndarray:
        rows, cols = np.nonzero(mask)
        return np.stack([cols, rows], axis=1) * 0.001


def square(shape: tuple[int, int], x: int, y: int, side: int = 60) -> np.ndarray:
    mask = np.zeros(shape, bool)
    mask[y:y + side, x:x + side] = True
    return mask


def test_a_layout_keeps_its_pads_and_drops_a_stray_patch() -> None:
    shape = (400, 900)
    table = FlatTable(shape)
    slot = SlotShape(0.0036, 1.0)  # 6 cm pads at a 8 cm pitch
    row = [square(shape, 20 + 80 * k, 20) for k in range(5)]
    stray = square(shape, 800, 300)
    kept = pad_cluster(table, [*row, stray], slot, seed=2)  # type: ignore[arg-type]
    assert len(kept) == 5 and not any(k is stray for k in kept)
    # the robot sees only the two ends of the row (the middle pads hold boxes): not linked, but within the extent
    ends = [row[0], row[4], stray]
    assert len(pad_cluster(table, ends, slot, seed=0)) == 1  # type: ignore[arg-type]
    within = pads_within(table, ends, 0.4)  # type: ignore[arg-type]
    assert len(within) == 2 and not any(k is stray for k in within)


def test_a_low_board_under_noisy_depth_is_the_tray() -> None:
    """A 4.5 mm board 1 m away under 2 mm depth noise: found whole at 3 mm above the table."""
    h, w = 240, 320
    k = Intrinsics(300.0, 300.0, w / 2, h / 2)
    depth = np.full((h, w), 1.0, np.float32)
    board = np.zeros((h, w), bool)
    board[70:170, 90:250] = True  # 0.53 x 0.33 m
    depth[board] -= 0.0045
    rng = np.random.default_rng(0)
    noisy = depth + rng.normal(0.0, 0.002, depth.shape).astype(np.float32)
    table = build_tabletop(noisy, k, seed=0, object_height_m=0.01, min_region_px=40)
    assert table is not None and table.has_tray
    assert (table.outline & board).sum() > 0.9 * board.sum()
    assert (table.outline & ~board).sum() < 0.1 * board.sum()


def test_cavities_joined_where_walls_lost_their_depth_are_split_by_the_expected_footprint() -> None:
    """Three 30 px cavities whose walls kept their depth only in part: one region, as large as the three, that the
    pixel rule (no typical cavity to compare with) keeps whole and the demonstrated slot's footprint splits."""
    h, w = 200, 260
    k = Intrinsics(300.0, 300.0, w / 2, h / 2)
    depth = np.full((h, w), 1.0, np.float32)
    depth[60:140, 40:220] -= 0.03  # the tray: top 30 mm above the table
    for c in range(3):
        x0 = 65 + 45 * c
        depth[85:115, x0:x0 + 30] = 1.0 - 0.005  # floor 5 mm above the table
    for x0 in (95, 140):  # the two walls between them, each with a 5 px gap where the depth was lost
        depth[98:103, x0:x0 + 15] = 1.0 - 0.005
    table = build_tabletop(depth, k, seed=0, object_height_m=0.01, min_region_px=40)
    assert table is not None and table.has_tray
    assert len(cavities(table, 0.003, 40)) == 1
    expected = (30 / 300.0) ** 2  # one cavity's footprint at 1 m
    split = cavities(table, 0.003, 40, expected_m2=expected)
    assert len(split) == 3
    for c in range(3):  # each cavity is one part, with at most the stubs of the gaps beside it
        truth = np.zeros((h, w), bool)
        truth[85:115, 65 + 45 * c:95 + 45 * c] = True
        assert sum(int((part & truth).sum()) > 0.95 * truth.sum() and part.sum() < 1.3 * truth.sum() for part in split) == 1


def seat_board(shade: float, raised_m: float = 0.0) -> tuple[Tabletop, np.ndarray, list[np.ndarray], SlotShape]:
    """A 1.5 cm board 0.6 m below the camera with four 30 px pink pads on its yellow top, the first with a cast
    shadow (RGB times ``shade``) over two fifths of it and the board beside it, and those two fifths read
    ``raised_m`` above the board (a raised plate under depth noise): the tabletop, the Lab image, the pads' true
    masks and their shape."""
    h, w = 240, 320
    k = Intrinsics(300.0, 300.0, w / 2, h / 2)
    depth = np.full((h, w), 0.6, np.float32)
    depth[70:170, 60:260] -= 0.015
    depth[105:135, 75:87] -= raised_m
    table = build_tabletop(depth, k, seed=0, object_height_m=0.01, min_region_px=40)
    assert table is not None and table.has_tray
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[...] = (210, 200, 150)  # a yellow top
    pads = [square((h, w), 75 + 45 * c, 105, 30) for c in range(4)]
    for pad in pads:
        rgb[pad] = (200, 90, 140)
    shadow = np.zeros((h, w), bool)
    shadow[95:145, 65:87] = True  # the left 12 px of the first pad (x 75-104) and the top beside it
    rgb[shadow] = (rgb[shadow] * shade).astype(np.uint8)
    shape = slot_shape(table, pads[1], on_surface=True)
    return table, lab_image(rgb), pads, shape


@pytest.mark.parametrize("lost", ["in shadow", "read above the tray top"])
def test_a_seat_partly_lost_by_its_colour_region_is_found_whole(lost: str) -> None:
    table, lab, pads, shape = seat_board(0.5, 0.0) if lost == "in shadow" else seat_board(1.0, 0.008)
    seat = HumanSeat(lab, lab, np.median(lab[pads[1]], axis=0), shape, [])
    nothing = np.zeros(lab.shape[:2], bool)
    found = seat.in_robot(table, nothing)
    assert len(found) == 4
    # the colour step (what registers a layout) keeps only the rest of the first pad
    assert max(iou(f, pads[0]) for f in found) < 0.65  # 18 of its 30 columns
    # the seats a placement goes to: the first pad as whole as the others, and those whole already as they were
    whole = in_full(seat, table, found, nothing)
    assert min(max(iou(f, pad) for f in whole) for pad in pads) > 0.9
    assert all(np.array_equal(w, f) for w, f in zip(whole, found, strict=True) if iou(f, pads[0]) == 0)


def test_a_seat_of_the_surface_chromaticity_is_not_grown() -> None:
    """A light grey pad on a darker grey top: the top is "the seat in shade" by chromaticity, and is not taken."""
    table, _, pads, shape = seat_board(1.0)
    grey = np.zeros((*pads[0].shape, 3), np.uint8)
    grey[...] = 90
    grey[pads[0]] = 170
    lab = lab_image(grey)
    assert seats_module.with_lost_part(lab, table, tray_top_mask(table, 0.005), pads[0], shape) is pads[0]


def test_a_seat_found_by_colour_gets_its_edge_back() -> None:
    """A 12 px round seat drawn anti-aliased and seen through a lens blur: its colour region (a tight tolerance) loses
    the outline's mixed pixels, which with_edge takes back, and not a pixel of the plain surface beyond."""
    h, w, scale = 80, 80, 8
    fine = np.zeros((h * scale, w * scale, 3), np.uint8)
    fine[...] = (210, 200, 150)
    cv2.circle(fine, (40 * scale, 40 * scale), 12 * scale, (200, 90, 140), -1)
    rgb = cv2.GaussianBlur(cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA), (0, 0), 1.0)
    lab = lab_image(rgb)
    yy, xx = np.mgrid[0:h, 0:w]
    truth = (xx + 0.5 - 40) ** 2 + (yy + 0.5 - 40) ** 2 <= 12**2  # the pixels whose centre lies on the seat
    core = np.linalg.norm(lab - lab[40, 40], axis=2) < 8
    assert iou(core, truth) < 0.85
    grown = seats_module.with_edge(lab, np.ones((h, w), bool), core)
    assert iou(grown, truth) > 0.95
    assert not (grown & ~cv2.dilate(truth.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)).any()


def test_a_wide_hole_beyond_the_table_is_no_tray() -> None:
    """A camera looking obliquely at a bare table whose far part beyond 40 rows has no depth (the sky beyond its edge):
    the holes filled from the table's far edge read up to centimetres above the plane along those rays, a wide flat
    region that passed for the tray before; the regions keep to what the sensor measured."""
    h, w = 240, 320
    k = Intrinsics(300.0, 300.0, w / 2, h / 2)
    tilt = np.deg2rad(50.0)
    normal = np.array([0.0, -np.sin(tilt), -np.cos(tilt)])
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    rays = np.stack([(cols - k.cx) / k.fx, (rows - k.cy) / k.fy, np.ones((h, w))], axis=-1)
    depth = (normal @ np.array([0.0, 0.0, 1.0]) / (rays @ normal)).astype(np.float32)  # the plane through (0, 0, 1 m)
    depth[:40] = 0.0
    table = build_tabletop(depth, k, seed=0, object_height_m=0.01, min_region_px=40)
    assert table is not None
    assert not table.has_tray and not table.regions


def test_a_box_standing_over_the_tray_edge_does_not_widen_its_outline() -> None:
    """A 2 cm tray with an 8 cm box standing over its right edge, its side seen aslant (no depth jump to cut it off):
    the box is part of the tray's region, and the outline is the tray's own (the hull of what is no higher than its
    top), not the box's part beyond it too."""
    h, w = 240, 320
    k = Intrinsics(300.0, 300.0, w / 2, h / 2)
    depth = np.full((h, w), 1.0, np.float32)
    tray = np.zeros((h, w), bool)
    tray[70:170, 60:200] = True
    depth[tray] -= 0.02
    depth[100:130, 185:225] = 1.0 - 0.08
    depth[100:130, 185:197] = np.linspace(1.0 - 0.02, 1.0 - 0.08, 12, dtype=np.float32)  # its side seen aslant: no jump
    table = build_tabletop(depth, k, seed=0, object_height_m=0.01, min_region_px=40)
    assert table is not None and table.has_tray
    assert (table.outline & ~tray).sum() < 0.02 * tray.sum()
    assert (table.outline & tray).sum() > 0.95 * tray.sum()
