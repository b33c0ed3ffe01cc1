"""datagen.scene3d: the ray caster's z-buffer, exact masks, the sensor models."""
from __future__ import annotations

import cv2
import numpy as np

from datagen.scene3d.camera import PinholeCamera, look_at
from datagen.scene3d.materials import Material
from datagen.scene3d.primitives import Box, Capsule, Cylinder, TablePlane
from datagen.scene3d.raycast import cast
from datagen.scene3d.sensor import DepthSensor
from datagen.scene3d.tray import Tray, pose_xy_yaw

GREY = Material(np.array([0.5, 0.5, 0.5]), None, 0.001)


def camera_at(position: tuple[float, float, float], target: tuple[float, float, float], f: float = 500.0) -> PinholeCamera:
    return PinholeCamera(f, f, 160.0, 120.0, 320, 240, look_at(np.array(position, float), np.array(target, float)))


def inside_polygon(shape: tuple[int, int], polygon: np.ndarray) -> np.ndarray:
    """Pixel centres (integer coordinates) strictly inside a convex polygon (N, 2), by edge signs."""
    v, u = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    signs = []
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        signs.append((b[0] - a[0]) * (v - a[1]) - (b[1] - a[1]) * (u - a[0]))
    signs = np.stack(signs)
    return (signs > 0).all(axis=0) | (signs < 0).all(axis=0)


def convex_hull(points: np.ndarray) -> np.ndarray:
    return cv2.convexHull(points.astype(np.float32)).reshape(-1, 2).astype(np.float64)


def test_a_box_in_front_occludes_the_one_behind() -> None:
    camera = camera_at((0.0, -0.4, 0.5), (0.0, 0.0, 0.0))
    far = Box("far", GREY, pose=pose_xy_yaw(0.0, 0.05, 0.02, 0.0), half=np.array([0.05, 0.05, 0.02]))
    near = Box("near", GREY, pose=pose_xy_yaw(0.0, -0.05, 0.03, 0.3), half=np.array([0.03, 0.03, 0.03]))
    alone = cast(camera, [far])
    both = cast(camera, [far, near])
    near_alone = cast(camera, [near])
    overlap = (alone.prim == 0) & (near_alone.prim == 0)
    assert overlap.sum() > 100
    assert (both.prim[overlap] == 1).all()  # the near box wins where both project
    np.testing.assert_array_equal(both.t[overlap], near_alone.t[overlap])
    assert (both.t[overlap] < alone.t[overlap]).all()
    # order of the primitives does not matter
    np.testing.assert_array_equal(cast(camera, [near, far]).t, both.t)


def test_depth_of_the_table_plane_is_the_analytic_camera_depth() -> None:
    camera = camera_at((0.12, -0.35, 0.6), (0.0, 0.05, 0.0))
    point = np.array([0.031, -0.027, 0.0])
    local = camera.world_to_camera @ np.append(point, 1.0)
    # shift the principal point so that the table point lands exactly on pixel (100, 70)
    cx = 100.0 - camera.fx * local[0] / local[2]
    cy = 70.0 - camera.fy * local[1] / local[2]
    shifted = PinholeCamera(camera.fx, camera.fy, cx, cy, 320, 240, camera.camera_to_world)
    hits = cast(shifted, [TablePlane("table", GREY, half_extent=1.0)])
    assert abs(hits.t[70, 100] - local[2]) < 1e-6


def test_box_mask_is_the_projected_silhouette() -> None:
    camera = camera_at((0.1, -0.3, 0.45), (0.0, 0.0, 0.0))
    box = Box("box", GREY, pose=pose_xy_yaw(0.01, 0.02, 0.025, 0.4), half=np.array([0.04, 0.025, 0.025]))
    hits = cast(camera, [TablePlane("table", GREY, half_extent=1.0), box])
    pixels, _ = camera.project(box.corners())
    expected = inside_polygon(camera.shape, convex_hull(pixels))
    mask = hits.prim == 1
    differ = mask != expected
    # a pixel may differ only if its centre lies on the silhouette's edge (within 1e-6 px)
    assert differ.sum() == 0, int(differ.sum())


def test_cavity_slot_mask_is_the_projected_opening() -> None:
    """Everything seen through a cavity's top opening is its floor or inner walls, and nothing else is."""
    tray = Tray("cavity", "rect", np.array([[-0.03, 0.0], [0.03, 0.0]]), np.array([0.022, 0.018]), np.array([0.06, 0.03]),
                0.006, 0.026, 0.006, True, GREY, None)
    pose = pose_xy_yaw(0.0, 0.0, 0.0, 0.5)
    camera = camera_at((0.15, -0.25, 0.35), (0.0, 0.0, 0.0))
    prims = [TablePlane("table", GREY, half_extent=1.0), *tray.primitives(pose)]
    hits = cast(camera, prims)
    points = camera.origin + np.where(np.isfinite(hits.t), hits.t, 0.0)[..., None] * camera.directions
    local = (points.reshape(-1, 3) - pose[:3, 3]) @ pose[:3, :3]
    on_tray = np.isin(hits.prim, [1, 2]).ravel()
    for k in range(2):
        mask = (tray.in_slot(local, k) & on_tray).reshape(camera.shape)
        cx, cy = tray.centers[k]
        hx, hy = tray.slot_half
        opening = np.array([[cx - hx, cy - hy, tray.top_z], [cx + hx, cy - hy, tray.top_z], [cx + hx, cy + hy, tray.top_z],
                            [cx - hx, cy + hy, tray.top_z]])
        pixels, _ = camera.project(opening @ pose[:3, :3].T + pose[:3, 3])
        expected = inside_polygon(camera.shape, pixels)
        assert expected.sum() > 200
        assert (mask != expected).sum() <= 0.01 * expected.sum()  # only edge pixels may differ
        # the walls hide part of the floor: some of the opening shows a wall, not the floor
        floor = (hits.prim == 1) & mask
        assert 0 < floor.sum() < mask.sum()


def test_cylinder_and_capsule_depths_are_analytic_on_their_axis() -> None:
    camera = camera_at((0.0, 0.0, 0.5), (0.0, 0.0, 0.0))
    cylinder = Cylinder("c", GREY, pose=pose_xy_yaw(0.0, 0.0, 0.04, 0.0), radius=0.02, half_height=0.04)
    hits = cast(camera, [cylinder])
    centre = camera.project(np.array([[0.0, 0.0, 0.08]]))[0][0]
    assert abs(hits.t[int(round(centre[1])), int(round(centre[0]))] - 0.42) < 1e-6
    capsule = Capsule("k", GREY, start=np.array([-0.05, 0.0, 0.1]), end=np.array([0.05, 0.0, 0.1]), radius=0.01)
    hits = cast(camera, [capsule])
    assert abs(hits.t[120, 160] - 0.39) < 1e-6 and abs(hits.t[120, 160 + 60] - 0.39) < 1e-6  # on top of the body


def sensor(**overrides: float) -> DepthSensor:
    fields = dict(sigma_ref_m=0.001, ref_m=0.5, edge_jump_m=0.012, edge_hole_probability=0.75, dropout_fraction=0.002,
                  max_range_m=3.0)
    fields.update(overrides)
    return DepthSensor(**fields)


def test_depth_noise_grows_quadratically_with_distance() -> None:
    rng = np.random.default_rng(0)
    model = sensor(dropout_fraction=0.0)
    stds = {}
    for z in (0.5, 1.0):
        measured = model.measure(np.full((200, 200), z), rng).astype(np.float64)
        errors = measured[measured > 0] - z * 1000.0
        stds[z] = float(np.sqrt(errors.var() - 1.0 / 12.0))  # minus the mm quantisation
    assert abs(stds[0.5] - 1.0) < 0.1 and abs(stds[1.0] - 4.0) < 0.3
    measured = model.measure(np.full((4, 4), 0.8), rng)
    assert measured.dtype == np.uint16 and (measured % 1 == 0).all()


def test_holes_appear_at_depth_edges_and_rarely_elsewhere() -> None:
    depth = np.full((200, 200), 0.6)
    depth[:, 100:] = 0.5  # a 10 cm step
    measured = sensor(sigma_ref_m=0.0).measure(depth, np.random.default_rng(1))
    edge = measured[:, 99:101]
    far_from_edge = np.concatenate([measured[:, :90], measured[:, 110:]], axis=1)
    assert 0.6 < (edge == 0).mean() < 0.9
    assert (far_from_edge == 0).mean() < 0.005
    np.testing.assert_array_equal(np.unique(far_from_edge[far_from_edge > 0]), [500, 600])
    nothing = np.zeros((10, 10))
    assert (sensor().measure(nothing, np.random.default_rng(0)) == 0).all()
