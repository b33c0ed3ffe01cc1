"""Flat seats across two views: the human seat's colour finds the robot's seats under another light, stray
patches of the colour are no seats, a layout keeps its pads, a low board is the tray, and the whole placement
lands in the demonstrated seat."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

import tests.slerp.synthetic_tabletop as synth
from slerp.geometry import Intrinsics
from slerp.place import DEFAULTS, Placer
from slerp.scene import load_scene
from slerp.seats import SlotShape, lab_image, pad_cluster, pads_within, seat_colour, seat_regions, tray_top_mask
from slerp.tabletop import build_tabletop, cavities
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
