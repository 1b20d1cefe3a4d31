"""Unit tests of ar_markers_correction.sim.simulator (ROS-free; no roscore)."""

import copy
import math
import os

import numpy as np
import pytest
import yaml

from ar_markers_correction.core import calibration
from ar_markers_correction.sim import simulator as sim

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORLDS = os.path.join(ROOT, 'config', 'worlds')
CIRS = os.path.join(WORLDS, 'cirs_real.yaml')
GAZEBO = os.path.join(WORLDS, 'gazebo_sim.yaml')

#: Least number of detections of every marker on one lap of each bundled world.
MIN_DETECTIONS_PER_LAP = 40


@pytest.fixture(scope='module')
def cirs():
    return sim.load_world(CIRS)


@pytest.fixture(scope='module')
def gazebo():
    return sim.load_world(GAZEBO)


@pytest.fixture(scope='module')
def cirs_run(cirs):
    return sim.simulate(cirs, seed=7)


@pytest.fixture(scope='module')
def gazebo_run(gazebo):
    return sim.simulate(gazebo, seed=7)


def camera(**kwargs):
    """The bundled worlds' camera: 0.10 m ahead, 0.20 m up, fov 62 deg, 4.5 m, 60 deg."""
    args = dict(mount_xyz=(0.10, 0.0, 0.20), fov_horizontal=math.radians(62.0),
                fov_vertical=math.radians(42.5), min_range=0.15, max_range=4.5,
                max_viewing_angle=math.radians(60.0))
    args.update(kwargs)
    return sim.CameraModel(**args)


def see(pose, marker_xyz, facing_deg, cam=None):
    """(seen, optical xyz) of one marker."""
    f = math.radians(facing_deg)
    seen, p = sim.visibility(pose, cam or camera(), np.array([marker_xyz], dtype=float),
                             np.array([[math.cos(f), math.sin(f), 0.0]]))
    return bool(seen[0]), p[0]


def polar_from_camera(pose, bearing_deg, dist, z=0.25):
    """World point at ``dist`` from the camera centre, ``bearing_deg`` left of the heading."""
    cx = pose[0] + 0.10 * math.cos(pose[2])
    cy = pose[1] + 0.10 * math.sin(pose[2])
    a = pose[2] + math.radians(bearing_deg)
    return [cx + dist * math.cos(a), cy + dist * math.sin(a), z], math.degrees(a) + 180.0


# ----------------------------------------------------------------------------------------
# Visibility geometry, against hand-computed cases
# ----------------------------------------------------------------------------------------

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
    T = sim.camera_mount_matrix(camera())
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
        p = sim.optical_positions(run.det_pose[k], cirs.camera, m.position[None, :])[0]
        np.testing.assert_allclose(run.det_true_xyz[j], p, atol=1e-12)
    # every simulated detection satisfies the limits
    rng = np.linalg.norm(run.det_true_xyz, axis=1)
    assert np.all(rng <= 4.5) and np.all(run.det_true_xyz[:, 2] > 0)
    assert np.all(np.abs(np.arctan2(run.det_true_xyz[:, 0], run.det_true_xyz[:, 2]))
                  <= math.radians(31.0) + 1e-12)


# ----------------------------------------------------------------------------------------
# True trajectory
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize('which', ['cirs', 'gazebo'])
def test_trajectory_is_the_integral_of_the_twist(which, request):
    world = request.getfixturevalue(which)
    run = request.getfixturevalue(which + '_run')
    dt = np.diff(run.t)
    np.testing.assert_allclose(dt, 1.0 / world.odom_rate, atol=1e-12)
    # independent midpoint integration of (v, w): within a few mm over the lap
    x, y, yaw = run.pose[0]
    worst = 0.0
    for k in range(len(run.t) - 1):
        v, w = run.twist[k]
        mid = yaw + 0.5 * w * dt[k]
        x, y, yaw = x + v * dt[k] * math.cos(mid), y + v * dt[k] * math.sin(mid), yaw + w * dt[k]
        worst = max(worst, math.hypot(x - run.pose[k + 1, 0], y - run.pose[k + 1, 1]))
        assert abs(yaw - run.pose[k + 1, 2]) < 1e-9
    assert worst < 0.005
    # step by step (no accumulation) the exact arc reproduces every sample
    for k in range(0, len(run.t) - 1, 7):
        nxt = sim._arc_step(run.pose[k, 0], run.pose[k, 1], run.pose[k, 2],
                            run.twist[k, 0], run.twist[k, 1], dt[k])
        np.testing.assert_allclose(nxt, run.pose[k + 1], atol=1e-12)


@pytest.mark.parametrize('which', ['cirs', 'gazebo'])
def test_route_starts_on_the_first_waypoint_and_closes(which, request):
    world = request.getfixturevalue(which)
    run = request.getfixturevalue(which + '_run')
    wp = world.waypoints
    np.testing.assert_allclose(run.pose[0, :2], wp[0], atol=1e-12)
    assert run.pose[0, 2] == pytest.approx(math.atan2(wp[1, 1] - wp[0, 1], wp[1, 0] - wp[0, 0]))
    np.testing.assert_allclose(run.twist[0], [0.0, 0.0], atol=0.01)   # starts from rest
    # back on the start, stopped, heading the same way (one lap = one or more full turns)
    assert math.hypot(*(run.pose[-1, :2] - wp[0])) < 0.01
    np.testing.assert_allclose(run.twist[-1], [0.0, 0.0], atol=1e-12)
    turns = (run.pose[-1, 2] - run.pose[0, 2]) / (2 * math.pi)
    assert abs(turns - round(turns)) * 2 * math.pi < 0.15 and round(turns) >= 1
    # the lap takes 60-120 s at real time (the demo replays it)
    assert 60.0 < run.meta['lap_done'] < 120.0
    assert run.t[-1] == pytest.approx(run.meta['lap_done'])


@pytest.mark.parametrize('which', ['cirs', 'gazebo'])
def test_trajectory_is_smooth_and_within_limits(which, request):
    world = request.getfixturevalue(which)
    run = request.getfixturevalue(which + '_run')
    rob = world.robot
    dt = 1.0 / world.odom_rate
    assert np.all(run.v >= 0.0) and np.all(run.v <= rob.speed + 1e-12)
    assert np.all(np.abs(run.w) <= rob.max_angular + 1e-12)
    assert np.all(np.abs(np.diff(run.v[:-1])) <= rob.max_accel * dt + 1e-12)
    assert np.all(np.abs(np.diff(run.w[:-1])) <= rob.max_angular_accel * dt + 1e-12)
    # inside the arena, clear of the walls and of the markers' carriers
    a = world.arena
    assert run.x.min() > a['x_min'] + 0.25 and run.x.max() < a['x_max'] - 0.25
    assert run.y.min() > a['y_min'] + 0.25 and run.y.max() < a['y_max'] - 0.25
    for m in world.markers:
        assert np.min(np.hypot(run.x - m.x, run.y - m.y)) > 0.3, m
    # it follows the route: never more than 0.15 m from the polyline
    route = sim._Route(world.waypoints)
    d = [np.min(np.hypot(*(route.xy - p).T)) for p in run.pose[::10, :2]]
    assert max(d) < 0.15


def test_duration_cuts_or_pads_the_run(cirs):
    short = sim.simulate(cirs, seed=1, duration=10.0)
    assert short.t[-1] == pytest.approx(10.0)
    assert len(short.t) == 501 and len(short.det_t) == 151
    assert short.meta['lap_done'] is None
    full = sim.simulate(cirs, seed=1)
    np.testing.assert_allclose(short.pose, full.pose[:501], atol=0)
    padded = sim.simulate(cirs, seed=1, duration=full.t[-1] + 5.0)
    n = len(full.t)
    np.testing.assert_allclose(padded.pose[:n], full.pose, atol=0)
    np.testing.assert_allclose(padded.pose[n:], np.repeat(full.pose[-1:], len(padded.t) - n, 0))
    assert np.all(padded.twist[n:] == 0.0)


def test_two_laps_close_twice(cirs):
    run = sim.simulate(cirs, seed=1, laps=2)
    one = sim.simulate(cirs, seed=1, laps=1)
    assert math.hypot(*(run.pose[-1, :2] - cirs.waypoints[0])) < 0.01
    assert run.meta['lap_done'] == pytest.approx(2 * one.meta['lap_done'], rel=0.05)


def test_no_lap_limit_keeps_driving_for_the_duration(cirs):
    one = sim.simulate(cirs, seed=1)
    run = sim.simulate(cirs, seed=1, laps=None, duration=one.t[-1] + 10.0)
    assert run.meta['laps'] is None and run.meta['lap_done'] is None
    tail = run.t > one.t[-1] + 2.0
    assert np.all(run.v[tail] > 0.05)                    # still driving the second lap


def test_follow_route_rejects_bad_arguments(cirs):
    with pytest.raises(ValueError):
        sim.follow_route(cirs, laps=None, duration=None)
    with pytest.raises(ValueError):
        sim.follow_route(cirs, laps=0)
    with pytest.raises(ValueError):
        sim.follow_route(cirs, laps=1, duration=-1.0)


# ----------------------------------------------------------------------------------------
# Visibility over a lap
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize('which', ['cirs', 'gazebo'])
def test_every_marker_is_seen_many_times_per_lap(which, request):
    world = request.getfixturevalue(which)
    run = request.getfixturevalue(which + '_run')
    counts = run.detection_counts()
    assert list(counts) == [m.id for m in world.markers]
    for marker_id, n in counts.items():
        assert n >= MIN_DETECTIONS_PER_LAP, (world.name, marker_id, n)
        stamps = run.det_t[run.det_frame[run.det_id == marker_id]]
        assert stamps.max() - stamps.min() > 2.0          # over more than one glimpse
    # at most one detection per marker per frame, frames in order
    key = run.det_frame * 1000 + run.det_id
    assert len(np.unique(key)) == len(key)
    assert np.all(np.diff(run.det_frame) >= 0)


def test_frames_iterate_every_detection(gazebo_run):
    run = gazebo_run
    frames = list(run.frames())
    assert len(frames) == len(run.det_t)
    np.testing.assert_allclose([f[0] for f in frames], np.arange(len(frames)) / 15.0)
    flat = [d for _, dets in frames for d in dets]
    assert len(flat) == len(run.det_id)
    assert [d[0] for d in flat] == list(run.det_id)
    np.testing.assert_allclose([d[1:] for d in flat], run.det_xyz)


def test_accepted_ids_cover_the_markers(cirs, gazebo):
    assert cirs.accepted_ids == [16, 17, 18, 19, 20, 21, 22, 23]
    for world in (cirs, gazebo):
        assert set(world.marker_ids) <= set(world.accepted_ids)
    assert {24, 25} <= set(gazebo.accepted_ids)
    assert sorted(cirs.marker_ids) == [17, 18, 19, 20, 21, 22]
    assert sorted(gazebo.marker_ids) == [20, 21, 22, 23, 24, 25]
    # SPEC positions (cm) stored in metres
    assert (cirs.marker(19).x, cirs.marker(19).y) == (2.76, 0.76)
    assert (gazebo.marker(25).x, gazebo.marker(25).y) == (2.89, 2.70)


# ----------------------------------------------------------------------------------------
# Camera bias (inverse of the thesis' correction) and noise
# ----------------------------------------------------------------------------------------

def test_worlds_use_the_thesis_correction(cirs, gazebo):
    for world in (cirs, gazebo):
        np.testing.assert_array_equal(world.noise.poly_x, calibration.THESIS_POLY_X)
        np.testing.assert_array_equal(world.noise.poly_z, calibration.THESIS_POLY_Z)
    assert cirs.noise.bias and cirs.noise.noise
    assert not gazebo.noise.bias and not gazebo.noise.noise


def test_invert_correction_on_a_grid():
    px, pz = calibration.THESIS_POLY_X, calibration.THESIS_POLY_Z
    xt, zt = np.meshgrid(np.linspace(-2.7, 2.7, 41), np.linspace(0.15, 4.5, 41))
    xm, zm = sim.invert_correction(px, pz, xt, zt)
    np.testing.assert_allclose(calibration.poly23(px, xm, zm), xt, atol=1e-10, rtol=0)
    np.testing.assert_allclose(calibration.poly23(pz, xm, zm), zt, atol=1e-10, rtol=0)
    # the bias is real: up to tens of centimetres in z far away (thesis: raw error 0.2 m)
    assert np.max(np.abs(zm - zt)) > 0.1
    # scalars work too
    x1, z1 = sim.invert_correction(px, pz, 0.5, 2.0)
    assert calibration.poly23(px, x1, z1) == pytest.approx(0.5, abs=1e-10)


def test_invert_correction_reproduces_the_spec_regression_vector():
    # SPEC: measured (0.07983572036027908, ., 3.1474907398223877) corrects to
    # (0.08223086916809581, ., 2.9944629432260492); inverting gives the measured value back
    xm, zm = sim.invert_correction(calibration.THESIS_POLY_X, calibration.THESIS_POLY_Z,
                                   0.08223086916809581, 2.9944629432260492)
    assert float(xm) == pytest.approx(0.07983572036027908, abs=1e-9)
    assert float(zm) == pytest.approx(3.1474907398223877, abs=1e-9)


def test_poly23_gradient_matches_finite_differences():
    p = calibration.THESIS_POLY_X
    x, y, h = 0.7, 2.3, 1e-6
    dx, dy = sim.poly23_gradient(p, x, y)
    assert dx == pytest.approx((calibration.poly23(p, x + h, y) - calibration.poly23(p, x - h, y))
                               / (2 * h), abs=1e-8)
    assert dy == pytest.approx((calibration.poly23(p, x, y + h) - calibration.poly23(p, x, y - h))
                               / (2 * h), abs=1e-8)


def test_correcting_noiseless_measurements_returns_the_truth(cirs):
    run = sim.simulate(cirs, seed=3, noise=False)
    assert run.meta['bias'] and not run.meta['noise']
    xyz, truth = run.det_xyz, run.det_true_xyz
    x_c = calibration.poly23(calibration.THESIS_POLY_X, xyz[:, 0], xyz[:, 2])
    z_c = calibration.poly23(calibration.THESIS_POLY_Z, xyz[:, 0], xyz[:, 2])
    np.testing.assert_allclose(x_c, truth[:, 0], atol=1e-9, rtol=0)
    np.testing.assert_allclose(z_c, truth[:, 2], atol=1e-9, rtol=0)
    np.testing.assert_array_equal(xyz[:, 1], truth[:, 1])               # y' = y
    assert np.max(np.abs(xyz - truth)) > 0.05                          # the bias is there
    # the corrector's own model (the file the corrector node loads) agrees
    model = calibration.CalibrationModel.from_yaml(os.path.join(ROOT, 'config',
                                                                'calibration_thesis.yaml'))
    corrected = np.column_stack(model.correct(xyz[:, 0], xyz[:, 1], xyz[:, 2]))
    np.testing.assert_allclose(corrected, truth, atol=1e-9, rtol=0)
    # and the simulator's noise model is the corrector's deviation model at the truth
    sigma = np.column_stack(model.deviation(truth[:, 0], truth[:, 2]))
    np.testing.assert_allclose(sim.sigma_model(cirs.noise, truth), sigma, rtol=1e-12)


def test_gazebo_world_is_perfect(gazebo_run):
    np.testing.assert_array_equal(gazebo_run.det_xyz, gazebo_run.det_true_xyz)
    assert not gazebo_run.meta['bias'] and not gazebo_run.meta['noise']


def test_sigma_model_is_the_thesis_poly2(cirs):
    s = sim.sigma_model(cirs.noise, np.array([[1.0, 0.3, 2.0], [-1.5, 0.0, 4.0],
                                              [0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(s[0], [-0.0016 + 0.00828, 0.01, 4 * 0.0009857 + 2 * 0.006637])
    np.testing.assert_allclose(s[1], [-0.0016 * 2.25 + 0.00828 * 1.5, 0.01,
                                      16 * 0.0009857 + 4 * 0.006637])
    np.testing.assert_allclose(s[2], [0.001, 0.01, 0.001])              # the floor


def test_noise_std_matches_the_model(cirs):
    noisy = sim.simulate(cirs, seed=11, laps=3)
    clean = sim.simulate(cirs, seed=11, laps=3, noise=False)
    np.testing.assert_array_equal(noisy.det_true_xyz, clean.det_true_xyz)
    sigma = sim.sigma_model(cirs.noise, noisy.det_true_xyz)
    u = (noisy.det_xyz - clean.det_xyz) / sigma                  # should be N(0, 1) per axis
    n = len(u)
    assert n > 2500
    se = 1.0 / math.sqrt(2 * n)                                  # std error of a std dev
    np.testing.assert_allclose(u.std(axis=0), 1.0, atol=4 * se)  # a 10 % error fails
    np.testing.assert_allclose(u.mean(axis=0), 0.0, atol=4 / math.sqrt(n))
    # and it is the z noise that grows with depth (thesis Figure 9.22)
    dz = (noisy.det_xyz - clean.det_xyz)[:, 2]
    far = noisy.det_true_xyz[:, 2] > 2.0
    near = noisy.det_true_xyz[:, 2] < 1.0
    assert dz[far].std() > 2 * dz[near].std()
    # the x, y, z noises are independent
    c = np.corrcoef(u.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 4 / math.sqrt(n))


def test_noise_flag_turns_noise_on_for_the_gazebo_world(gazebo):
    run = sim.simulate(gazebo, seed=2, noise=True)
    assert run.meta['noise'] and not run.meta['bias']
    d = run.det_xyz - run.det_true_xyz
    assert 0.0 < np.abs(d).max() < 0.2
    u = d / sim.sigma_model(gazebo.noise, run.det_true_xyz)
    assert u.std() == pytest.approx(1.0, abs=0.1)


def test_same_seed_same_run_different_seed_different_run(cirs):
    a = sim.simulate(cirs, seed=5)
    b = sim.simulate(cirs, seed=5)
    c = sim.simulate(cirs, seed=6)
    for name in sim.SimRun._ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.pose, c.pose)               # the trajectory is deterministic
    np.testing.assert_array_equal(a.det_true_xyz, c.det_true_xyz)
    assert not np.array_equal(a.det_xyz, c.det_xyz)
    assert np.all(np.any(a.det_xyz != c.det_xyz, axis=1))


def test_outliers_and_false_detections_are_off_by_default_and_flagged(cirs, cirs_run):
    assert np.all(cirs_run.det_flag == sim.FLAG_TRUE)
    run = sim.simulate(cirs, seed=4, outlier_probability=0.1, false_rate=0.2)
    assert run.meta['outlier_probability'] == 0.1 and run.meta['false_rate'] == 0.2
    false = run.det_flag == sim.FLAG_FALSE
    out = run.det_flag == sim.FLAG_OUTLIER
    n_frames, n_true = len(run.det_t), int(np.sum(~false))
    assert abs(false.sum() - 0.2 * n_frames) < 4 * math.sqrt(0.2 * 0.8 * n_frames)
    assert abs(out.sum() - 0.1 * n_true) < 4 * math.sqrt(0.1 * 0.9 * n_true)
    assert set(run.det_id[false]) == {30} and 30 not in cirs.accepted_ids
    assert np.all(np.diff(run.det_frame) >= 0)
    # false detections are inside the field of view and range
    g = run.det_xyz[false]
    assert np.all(np.abs(np.arctan2(g[:, 0], g[:, 2])) <= math.radians(31.0))
    assert np.all(np.linalg.norm(g, axis=1) <= 4.5 + 0.1)
    # the genuine detections are the same as without them
    base = sim.simulate(cirs, seed=4)
    np.testing.assert_array_equal(run.det_true_xyz[~false], base.det_true_xyz)
    np.testing.assert_array_equal(run.det_xyz[~false & ~out], base.det_xyz[~out[~false]])
    assert sim.simulate(cirs, seed=4).detection_counts() == run.detection_counts()


# ----------------------------------------------------------------------------------------
# Caching
# ----------------------------------------------------------------------------------------

def test_save_and_load_npz(tmp_path, cirs_run):
    path = str(tmp_path / 'run.npz')
    cirs_run.save(path)
    back = sim.SimRun.load(path)
    for name in sim.SimRun._ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(cirs_run, name))
    assert back.meta == cirs_run.meta
    again = sim.SimRun.from_dict(cirs_run.to_dict())
    np.testing.assert_array_equal(again.det_xyz, cirs_run.det_xyz)
    assert back.meta['world'] == 'cirs_real' and back.meta['seed'] == 7


# ----------------------------------------------------------------------------------------
# World validation
# ----------------------------------------------------------------------------------------

def raw(path=CIRS):
    with open(path) as f:
        return yaml.safe_load(f)


def test_load_world_values(cirs):
    assert cirs.name == 'cirs_real'
    assert cirs.odom_rate == 50.0 and cirs.detection_rate == 15.0
    assert cirs.camera.fov_horizontal == pytest.approx(math.radians(62.0))
    assert cirs.camera.max_range == 4.5
    np.testing.assert_allclose(cirs.camera.mount_xyz, [0.10, 0.0, 0.20])
    assert cirs.marker(20).facing == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(cirs.marker(19).normal, [-1.0, 0.0, 0.0], atol=1e-15)
    assert cirs.waypoints.shape[1] == 2
    # every boundary-wall marker looks along the wall's inward normal
    inward = {'south': 90.0, 'east': 180.0, 'north': -90.0, 'west': 0.0}
    for m in cirs.markers:
        if m.wall in inward:
            assert math.degrees(m.facing) == pytest.approx(inward[m.wall])


@pytest.mark.parametrize('edit, message', [
    (lambda d: d.pop('markers'), "missing key 'markers'"),
    (lambda d: d['markers'][1].pop('facing_deg'), "markers[1]: missing key 'facing_deg'"),
    (lambda d: d['markers'][0].update(x='far'), 'markers[0].x: expected a number'),
    (lambda d: d['markers'][2].update(id=20), 'duplicate marker ids'),
    (lambda d: d.update(accepted_ids=[16, 17]), 'does not cover marker ids'),
    (lambda d: d['route'].update(waypoints=[[0, 0], [1, 1]]), 'at least 3'),
    (lambda d: d['route']['waypoints'].insert(1, d['route']['waypoints'][0]), 'zero length'),
    (lambda d: d['robot'].update(speed_mps=0.0), 'speed_mps: expected a positive value'),
    (lambda d: d['camera'].update(fov_horizontal_deg=200.0), 'fov_horizontal_deg'),
    (lambda d: d['camera'].update(max_viewing_angle_deg=95.0), 'max_viewing_angle_deg'),
    (lambda d: d['noise'].update(enabled='yes'), 'noise.enabled: expected true or false'),
    (lambda d: d['noise'].update(outlier_probability=2.0), 'expected a probability'),
    (lambda d: d['noise']['bias'].update(calibration_file='nowhere.yaml'), 'cannot load'),
    (lambda d: d['noise']['bias'].update(poly_x=[1.0]), 'give either calibration_file'),
    (lambda d: d['rates'].pop('odom_hz'), "rates: missing key 'odom_hz'"),
])
def test_world_validation_errors_name_the_key(edit, message):
    d = copy.deepcopy(raw())
    edit(d)
    with pytest.raises(sim.WorldError) as e:
        sim.world_from_dict(d, source='test.yaml', base_dir=WORLDS)
    assert message in str(e.value)
    assert 'test.yaml' in str(e.value)


def test_inline_bias_polynomials_and_defaults():
    d = copy.deepcopy(raw())
    del d['noise']['bias']['calibration_file']
    w = sim.world_from_dict(d)                                      # the thesis' by default
    np.testing.assert_array_equal(w.noise.poly_x, calibration.THESIS_POLY_X)
    d['noise']['bias'].update(poly_x=[0, 1, 0, 0, 0, 0, 0, 0, 0],
                              poly_z=[0, 0, 1, 0, 0, 0, 0, 0, 0])
    w = sim.world_from_dict(d)
    run = sim.simulate(w, seed=0, duration=20.0, noise=False)       # identity: no bias
    np.testing.assert_allclose(run.det_xyz, run.det_true_xyz, atol=1e-12)


def test_load_world_file_errors(tmp_path):
    with pytest.raises(sim.WorldError) as e:
        sim.load_world(str(tmp_path / 'missing.yaml'))
    assert 'missing.yaml' in str(e.value)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(u'markers: [1, 2\n')
    with pytest.raises(sim.WorldError) as e:
        sim.load_world(str(bad))
    assert 'bad.yaml' in str(e.value) and 'YAML' in str(e.value)
    bad.write_text(u'- 1\n- 2\n')
    with pytest.raises(sim.WorldError):
        sim.load_world(str(bad))
