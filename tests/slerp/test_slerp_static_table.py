"""slerp.static_table: the camera motion matched on the bare table, and a table whose texture repeats
turned (symmetric under a half turn about a point: checks, tiles, a texture repeated mirrored both ways), where the
match lands on the texture's turned twin and the motion comes out turned by 180 degrees; the dense search over turns
of the rectified tables where SIFT finds nothing (a camera across the table, a texture of soft blotches)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from slerp.geometry import Intrinsics, invert_transform
from slerp.registration import View, make_view, rotation_gap_deg, static_motion
from slerp.static_table import MaskedCorrelation, dense_table_motion, table_features, table_motion, turned_self_similarity
from slerp.tabletop import build_tabletop
from tests.slerp.synthetic_tabletop import camera_pose

WIDTH, HEIGHT = 640, 480
K = Intrinsics(520.0, 520.0, WIDTH / 2, HEIGHT / 2)
TEXEL_M = 0.004
HUMAN_CAMERA = camera_pose(np.array([0.05, -0.35, 0.5]), np.array([0.02, 0.0, 0.0]))
ROBOT_CAMERA = camera_pose(np.array([-0.1, 0.38, 0.55]), np.array([0.03, 0.02, 0.0]))  # across the table


def blotches(seed: int = 5, blur_texels: float = 1.5) -> np.ndarray:
    """(400, 400, 3) unit-variance colour noise, blurred: a table texture with no repeat."""
    noise = cv2.GaussianBlur(np.random.default_rng(seed).standard_normal((400, 400, 3)).astype(np.float32), (0, 0), blur_texels)
    return (noise - noise.mean()) / noise.std()


def table_view(camera: np.ndarray, texture: np.ndarray, symmetric: bool, name: str) -> View:
    """A bare table (z = 0) seen by ``camera``; ``symmetric``: the texture mirrored about both axes through the
    origin, so that a half turn about the origin maps it onto itself."""
    u, v = np.meshgrid(np.arange(WIDTH) + 0.0, np.arange(HEIGHT) + 0.0)
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], -1).reshape(-1, 3)
    directions = rays @ camera[:3, :3].T
    t = -camera[2, 3] / directions[:, 2]
    hit = camera[:3, 3][None] + t[:, None] * directions
    x, y = (np.abs(hit[:, 0]), np.abs(hit[:, 1])) if symmetric else (hit[:, 0], hit[:, 1])
    rows = np.clip(np.floor(y / TEXEL_M).astype(np.int64) + 200, 0, 399)
    cols = np.clip(np.floor(x / TEXEL_M).astype(np.int64) + 200, 0, 399)
    rgb = np.clip(128 + 45 * texture[rows, cols], 0, 255).reshape(HEIGHT, WIDTH, 3).astype(np.uint8)
    table = build_tabletop((t * rays[:, 2]).reshape(HEIGHT, WIDTH).astype(np.float32), K, 0)
    assert table is not None
    return make_view(rgb, table, name)


@pytest.fixture(scope="module")
def texture() -> np.ndarray:
    return blotches()


def test_the_camera_motion_is_matched_on_a_table_whose_texture_does_not_repeat(texture: np.ndarray) -> None:
    human = table_view(HUMAN_CAMERA, texture, False, "human_start")
    robot = table_view(ROBOT_CAMERA, texture, False, "robot")
    points, descriptors = table_features(human.image, human.tabletop)
    assert turned_self_similarity(human.tabletop.plane.normal, points, descriptors) is None
    motion = static_motion(human, robot)
    assert motion is not None and rotation_gap_deg(motion, invert_transform(ROBOT_CAMERA) @ HUMAN_CAMERA) < 1.0


def test_a_table_symmetric_under_a_half_turn_gives_no_camera_motion(texture: np.ndarray) -> None:
    """Seen from across the table, the texture's turned twin looks more like the point than the point itself: the
    matches all fit the motion turned by 180 degrees (the previous code returned it, 180 degrees off), which then
    set the tray's turn prior the wrong way round. The texture's self-similarity says that the turn is a guess."""
    human = table_view(HUMAN_CAMERA, texture, True, "human_start")
    robot = table_view(ROBOT_CAMERA, texture, True, "robot")
    points, descriptors = table_features(human.image, human.tabletop)
    twin_turn = turned_self_similarity(human.tabletop.plane.normal, points, descriptors)
    assert twin_turn is not None and abs(twin_turn) == pytest.approx(180.0, abs=2.0)
    assert static_motion(human, robot) is None


SIDE_CAMERA = camera_pose(np.array([0.45, 0.1, 0.5]), np.array([0.03, 0.02, 0.0]))  # a quarter turn round the table
FAR_CAMERA = camera_pose(np.array([-0.1, 0.45, 0.45]), np.array([0.03, 0.02, 0.0]))  # across it, lower


def motion_error(motion: np.ndarray, robot_camera: np.ndarray) -> tuple[float, float]:
    """(degrees, metres) between ``motion`` and the true camera motion from HUMAN_CAMERA to ``robot_camera``."""
    truth = invert_transform(robot_camera) @ HUMAN_CAMERA
    return rotation_gap_deg(motion, truth), float(np.linalg.norm(motion[:3, 3] - truth[:3, 3]))


@pytest.mark.parametrize("robot_camera", [SIDE_CAMERA, FAR_CAMERA], ids=["side", "across"])
def test_soft_blotches_from_around_the_table_give_the_motion_by_the_dense_search(robot_camera: np.ndarray) -> None:
    """Blotches 3 cm across give SIFT too few consistent matches between cameras 90-180 degrees apart (the code before
    the dense search returned None); the dense search finds the turn to its 5-degree step and the shift to 2 cm."""
    soft = blotches(5, 8.0)
    human, robot = table_view(HUMAN_CAMERA, soft, False, "human_start"), table_view(robot_camera, soft, False, "robot")
    motion = table_motion((human.image, human.tabletop), (robot.image, robot.tabletop))
    assert motion is not None
    turn_deg, shift_m = motion_error(motion, robot_camera)
    assert turn_deg < 2.5 and shift_m < 0.02


def test_the_dense_search_refuses_another_table_and_a_texture_repeated_turned() -> None:
    soft = blotches(5, 3.0)
    human = table_view(HUMAN_CAMERA, soft, False, "human_start")
    robot = table_view(FAR_CAMERA, soft, False, "robot")
    motion = dense_table_motion((human.image, human.tabletop), (robot.image, robot.tabletop))
    assert motion is not None and motion_error(motion, FAR_CAMERA)[0] < 2.5
    other = table_view(FAR_CAMERA, blotches(9, 3.0), False, "robot")  # the background setting: a new table
    assert dense_table_motion((human.image, human.tabletop), (other.image, other.tabletop)) is None
    human, robot = table_view(HUMAN_CAMERA, soft, True, "human_start"), table_view(FAR_CAMERA, soft, True, "robot")
    assert dense_table_motion((human.image, human.tabletop), (robot.image, robot.tabletop)) is None


def test_the_masked_correlation_matches_a_direct_computation_at_every_shift() -> None:
    """Padfield's FFT form against the NCC of the overlapping masked pixels computed one shift at a time."""
    rng = np.random.default_rng(3)
    fixed, moving = rng.standard_normal((9, 11)).astype(np.float32), rng.standard_normal((7, 8)).astype(np.float32)
    fixed_mask = (rng.random(fixed.shape) > 0.3).astype(np.float32)
    moving_mask = (rng.random(moving.shape) > 0.3).astype(np.float32)
    ncc, overlap = MaskedCorrelation(fixed, fixed_mask, moving.shape)(moving, moving_mask)
    height, width = ncc.shape
    checked = 0
    for dy in range(-moving.shape[0] + 1, fixed.shape[0]):
        for dx in range(-moving.shape[1] + 1, fixed.shape[1]):
            pairs = [(fixed[y + dy, x + dx], moving[y, x]) for y in range(moving.shape[0]) for x in range(moving.shape[1])
                     if 0 <= y + dy < fixed.shape[0] and 0 <= x + dx < fixed.shape[1] and fixed_mask[y + dy, x + dx] and moving_mask[y, x]]
            assert overlap[dy % height, dx % width] == max(len(pairs), 1)
            if len(pairs) < 3:
                continue
            a, b = np.array(pairs, np.float64).T
            direct = ((a - a.mean()) * (b - b.mean())).sum() / np.sqrt(((a - a.mean()) ** 2).sum() * ((b - b.mean()) ** 2).sum())
            assert ncc[dy % height, dx % width] == pytest.approx(direct, abs=1e-3)
            checked += 1
    assert checked > 100
