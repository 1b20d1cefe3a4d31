"""Unit tests of ar_markers_correction.sim.camera_geometry (ROS-free; no roscore): the mount
transform, optical positions and visibility limits against hand-computed cases, and the true
detections of a simulated run against the geometry."""

import math
import os

import numpy as np
import pytest

from ar_markers_correction.sim import simulator as sim
from ar_markers_correction.sim.camera_geometry import (camera_mount_matrix, optical_positions,
                                                       visibility)
from ar_markers_correction.sim.world import CameraModel, load_world

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORLDS = os.path.join(ROOT, 'config', 'worlds')
CIRS = os.path.join(WORLDS, 'cirs_real.yaml')


@pytest.fixture(scope='module')
def cirs():
    return load_world(CIRS)


@pytest.fixture(scope='module')
def cirs_run(cirs):
    return sim.simulate(cirs, seed=7)


def camera(**kwargs):
    """The bundled worlds' camera: 0.10 m ahead, 0.20 m up, fov 62 deg, 4.5 m, 60 deg."""
    args = dict(mount_xyz=(0.10, 0.0, 0.20), fov_horizontal=math.radians(62.0),
                fov_vertical=math.radians(42.5), min_range=0.15, max_range=4.5,
                max_viewing_angle=math.radians(60.0))
    args.update(kwargs)
    return CameraModel(**args)


def see(pose, marker_xyz, facing_deg, cam=None):
    """(seen, optical xyz) of one marker."""
    f = math.radians(facing_deg)
    seen, p = visibility(pose, cam or camera(), np.array([marker_xyz], dtype=float),
                         np.array([[math.cos(f), math.sin(f), 0.0]]))
    return bool(seen[0]), p[0]


def polar_from_camera(pose, bearing_deg, dist, z=0.25):
    """World point at ``dist`` from the camera centre, ``bearing_deg`` left of the heading."""
    cx = pose[0] + 0.10 * math.cos(pose[2])
    cy = pose[1] + 0.10 * math.sin(pose[2])
    a = pose[2] + math.radians(bearing_deg)
    return [cx + dist * math.cos(a), cy + dist * math.sin(a), z], math.degrees(a) + 180.0


def test_marker_straight_ahead_at_2m():
    seen, p = see([0.0, 0.0, 0.0], [2.0, 0.0, 0.25], 180.0)
    assert seen
    # optical x right, y down, z forward: 5 cm above the camera, 2 m - 0.10 m mount ahead
    np.testing.assert_allclose(p, [0.0, -0.05, 1.90], atol=1e-12)


def test_marker_ahead_of_a_turned_robot():
    # robot at (1, 1) looking north; marker 2 m north of the base, facing south
    seen, p = see([1.0, 1.0, math.pi / 2], [1.0, 3.0, 0.25], -90.0)
    assert seen
    np.testing.assert_allclose(p, [0.0, -0.05, 1.90], atol=1e-12)


def test_left_and_right_and_height_signs():
    # a marker 0.3 m to the left (world +y for yaw 0) appears at negative optical x
    seen, p = see([0.0, 0.0, 0.0], [2.0, 0.3, 0.45], 180.0)
    assert seen
    np.testing.assert_allclose(p, [-0.3, -0.25, 1.90], atol=1e-12)
    seen, p = see([0.0, 0.0, 0.0], [2.0, -0.3, 0.10], 180.0)
    np.testing.assert_allclose(p, [0.3, 0.10, 1.90], atol=1e-12)


@pytest.mark.parametrize('bearing, expected', [(0.0, True), (30.0, True), (-30.0, True),
                                               (32.0, False), (35.0, False), (-35.0, False)])
def test_horizontal_field_of_view_62_deg(bearing, expected):
    pose = [0.5, -0.2, 0.3]
    xyz, facing = polar_from_camera(pose, bearing, 2.0, z=0.20)   # faces the camera
    seen, p = see(pose, xyz, facing)
    assert seen is expected
    np.testing.assert_allclose(math.degrees(math.atan2(-p[0], p[2])), bearing, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(p), 2.0, atol=1e-12)


@pytest.mark.parametrize('dist, expected', [(1.0, True), (4.4, True), (4.5, True),
                                            (4.6, False), (6.0, False), (0.1, False)])
def test_range_limits(dist, expected):
    pose = [0.0, 0.0, 0.0]
    xyz, facing = polar_from_camera(pose, 0.0, dist, z=0.20)
    assert see(pose, xyz, facing)[0] is expected


@pytest.mark.parametrize('face_off_deg, expected', [(0.0, True), (55.0, True), (-55.0, True),
                                                    (65.0, False), (-65.0, False),
                                                    (120.0, False), (180.0, False)])
def test_viewing_angle_and_back_face(face_off_deg, expected):
    # 180: the camera looks at the back of the marker; 65: beyond the 60 deg limit
    pose = [0.0, 0.0, 0.0]
    xyz, facing = polar_from_camera(pose, 10.0, 2.0, z=0.20)
    assert see(pose, xyz, facing + face_off_deg)[0] is expected


def test_marker_behind_the_camera_is_not_seen():
    assert not see([0.0, 0.0, 0.0], [-2.0, 0.0, 0.25], 0.0)[0]


def test_camera_mount_matrix_maps_optical_axes_to_base():
    T = camera_mount_matrix(camera())
    np.testing.assert_allclose(T[:3, :3].dot([0, 0, 1]), [1, 0, 0], atol=1e-15)   # z fwd
    np.testing.assert_allclose(T[:3, :3].dot([1, 0, 0]), [0, -1, 0], atol=1e-15)  # x right
    np.testing.assert_allclose(T[:3, :3].dot([0, 1, 0]), [0, 0, -1], atol=1e-15)  # y down
    np.testing.assert_allclose(T[:3, 3], [0.10, 0.0, 0.20])
    # a yawed mount (camera looking left) sees a marker on the robot's left straight ahead
    cam = camera(mount_xyz=(0.0, 0.0, 0.20), mount_rpy=(0.0, 0.0, math.pi / 2))
    seen, p = see([0.0, 0.0, 0.0], [0.0, 2.0, 0.20], -90.0, cam)
    assert seen
    np.testing.assert_allclose(p, [0.0, 0.0, 2.0], atol=1e-12)


def test_simulated_true_positions_match_the_geometry(cirs_run, cirs):
    run = cirs_run
    for j in range(0, len(run.det_id), 97):
        k = run.det_frame[j]
        m = cirs.marker(run.det_id[j])
        p = optical_positions(run.det_pose[k], cirs.camera, m.position[None, :])[0]
        np.testing.assert_allclose(run.det_true_xyz[j], p, atol=1e-12)
    # every simulated detection satisfies the limits
    rng = np.linalg.norm(run.det_true_xyz, axis=1)
    assert np.all(rng <= 4.5) and np.all(run.det_true_xyz[:, 2] > 0)
    assert np.all(np.abs(np.arctan2(run.det_true_xyz[:, 0], run.det_true_xyz[:, 2]))
                  <= math.radians(31.0) + 1e-12)
