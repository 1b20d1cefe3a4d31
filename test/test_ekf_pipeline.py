"""The ROS-free EKF-SLAM pipeline (core.pipeline.EkfSlamPipeline) on a seeded synthetic run.

The run is generated here, independently of the package's simulator: a unicycle driving a
circle, the noisy twist the odomNoise node would publish, and markers seen in the robot frame
with known Gaussian noise.
"""
import math

import numpy as np
import pytest

from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.pipeline import DEFAULTS, EkfSlamPipeline, merge_params
from ar_markers_correction.filters import TurtlebotEkfSlam
from ar_markers_correction.filters.angles import wrap_angle

LANDMARKS = {16: (2.0, 0.0), 17: (0.0, 2.2), 18: (-2.0, 0.3), 19: (0.2, -2.1), 20: (1.5, 1.6)}
SIGMA_V, SIGMA_W, SIGMA_M = 0.07, 0.06, 0.02


def synthetic_run(seed, duration=60.0, odom_rate=50.0, frame_rate=15.0):
    """Truth, noisy twists and marker frames of a circle of radius 1.2 m around the origin."""
    rng = np.random.RandomState(seed)
    v, w = 0.2, 0.2 / 1.2
    dt = 1.0 / odom_rate
    n = int(duration * odom_rate)
    t = np.arange(n) * dt
    yaw = w * t
    # start at (1.2, 0) heading +y: circle about the origin, closed form
    truth = np.stack([1.2 * np.cos(yaw), 1.2 * np.sin(yaw), wrap_angle(yaw + math.pi / 2)], 1)
    twists = np.stack([v + SIGMA_V * rng.randn(n), np.zeros(n), w + SIGMA_W * rng.randn(n)], 1)
    frames = []
    step = int(round(odom_rate / frame_rate))
    for k in range(0, n, step):
        x, y, th = truth[k]
        c, s = math.cos(th), math.sin(th)
        seen = []
        for mid, (lx, ly) in LANDMARKS.items():
            bx, by = c * (lx - x) + s * (ly - y), -s * (lx - x) + c * (ly - y)
            if 0.2 < bx < 4.5 and abs(math.atan2(by, bx)) < math.radians(31):
                z = np.array([bx, by]) + SIGMA_M * rng.randn(2)
                seen.append((mid, z, np.eye(2) * SIGMA_M ** 2))
        frames.append((t[k], seen))
    return t, truth, twists, frames


def run_pipeline(pipe, t, twists, frames):
    fi = 0
    poses = []
    for k in range(len(t)):
        while fi < len(frames) and frames[fi][0] <= t[k]:
            pipe.on_markers(*frames[fi])
            fi += 1
        pipe.on_odom(t[k], twists[k])
        poses.append(pipe.pose()[0])
    return np.array(poses)


def dead_reckoning(t, twists, x0):
    x = np.array(x0, dtype=float)
    out = []
    for k in range(len(t)):
        if k:
            dt = t[k] - t[k - 1]
            v, w = twists[k, 0], twists[k, 2]
            x = x + [v * dt * math.cos(x[2]), v * dt * math.sin(x[2]), w * dt]
        out.append(x.copy())
    return np.array(out)


def start_params(truth):
    return {'initial_pose': [float(v) for v in truth[0]]}


def test_slam_beats_dead_reckoning_and_maps_every_landmark():
    t, truth, twists, frames = synthetic_run(seed=3)
    pipe = EkfSlamPipeline(start_params(truth))
    est = run_pipeline(pipe, t, twists, frames)
    dr = dead_reckoning(t, twists, truth[0])
    err = np.linalg.norm(est[:, :2] - truth[:, :2], axis=1)
    err_dr = np.linalg.norm(dr[:, :2] - truth[:, :2], axis=1)
    rmse, rmse_dr = np.sqrt(np.mean(err ** 2)), np.sqrt(np.mean(err_dr ** 2))
    assert rmse < 0.10, rmse
    assert rmse < rmse_dr / 3.0, (rmse, rmse_dr)
    lm = pipe.landmarks()
    assert sorted(lm) == sorted(LANDMARKS)
    for mid, (mean, cov) in lm.items():
        assert np.linalg.norm(mean - LANDMARKS[mid]) < 0.12, (mid, mean)
        assert np.all(np.linalg.eigvalsh(cov) > 0)
    assert pipe.counters()['landmarks_added'] == len(LANDMARKS)
    assert pipe.counters()['updates'] > 100


def test_reported_covariance_is_consistent():
    """Average NEES of the final pose over seeded runs is within a wide band around 3."""
    nees = []
    for seed in range(8):
        t, truth, twists, frames = synthetic_run(seed=100 + seed, duration=30.0)
        pipe = EkfSlamPipeline(start_params(truth))
        run_pipeline(pipe, t, twists, frames)
        pose, cov = pipe.pose()
        e = pose - truth[-1]
        e[2] = wrap_angle(e[2])
        nees.append(float(e.dot(np.linalg.solve(cov, e))))
    assert 0.3 < np.mean(nees) < 12.0, nees


def test_new_landmark_needs_agreeing_sightings():
    pipe = EkfSlamPipeline({'min_sightings': 3, 'init_agreement': 0.1, 'init_min_fraction': 0.0})
    R = np.eye(2) * 1e-4

    def frame(t, xy):   # a frame, then the odometry that reaches its stamp
        assert pipe.on_markers(t, [(16, xy, R)]).status is Status.QUEUED
        assert pipe.on_odom(t + 0.005, [0, 0, 0]).applied == ((t, Status.OK),)

    pipe.on_odom(0.0, [0, 0, 0])
    frame(0.01, [1.0, 0.0])
    frame(0.02, [1.5, 0.0])   # disagrees: 0.5 m away
    frame(0.03, [1.0, 0.0])
    assert 16 not in pipe.landmarks()
    frame(0.04, [1.0, 0.01])
    frame(0.05, [1.0, 0.0])
    assert 16 in pipe.landmarks()
    mean, _ = pipe.landmarks()[16]
    assert np.allclose(mean, [1.0, 0.0], atol=0.02)


def test_bad_and_out_of_order_input_is_dropped_and_counted():
    # a landmark after 3 sightings; late frames dropped as stale (re-filtering them:
    # test_late_frames.py)
    pipe = EkfSlamPipeline({'init_min_fraction': 0.0, 'refilter_late_frames': False})
    R = np.eye(2) * 1e-4
    assert pipe.on_markers(0.0, [(16, [1.0, 0.0], R)]).status is Status.NO_ODOM
    assert pipe.on_odom(1.0, [0.1, 0, 0]).status is Status.FIRST
    assert pipe.on_odom(1.02, [0.1, 0, 0]).status is Status.OK
    assert pipe.on_odom(1.01, [0.1, 0, 0]).status is Status.STALE
    assert pipe.on_odom(1.03, [float('nan'), 0, 0]).status is Status.NON_FINITE
    assert pipe.on_odom(1.03, [0.1, 0, float('inf')]).status is Status.NON_FINITE
    assert pipe.on_markers(1.015, [(16, [1.0, float('nan')], R)]).status is Status.OK
    assert pipe.counters()['markers_non_finite'] == 1
    assert pipe.on_markers(1.01, []).status is Status.STALE
    assert pipe.on_markers(0.5, []).status is Status.STALE
    assert pipe.counters() == dict(pipe.counters(), odom_stale=1, odom_non_finite=2,
                                   markers_stale=2, markers_non_finite=1)
    assert np.all(np.isfinite(pipe.slam.get_x())) and np.all(np.isfinite(pipe.slam.get_P()))
    for k in range(3):   # newer than the odometry: they wait for it
        assert pipe.on_markers(1.025 + 0.001 * k, [(16, [1.0, 0.0], R)]).status is Status.QUEUED
    assert len(pipe.landmarks()) == 0
    res = pipe.on_odom(1.04, [0.1, 0, 0])
    assert res.status is Status.OK
    assert [f.status for f in res.applied] == [Status.OK] * 3
    for t in (2.0, 2.8, 3.6):
        assert pipe.on_odom(t, [0.1, 0, 0]).status is Status.OK
    assert pipe.on_markers(1.5, []).status is Status.TOO_OLD    # > max_marker_age = 2 s
    assert len(pipe.landmarks()) == 1
    # a bag restarted: the stamps jump back by more than reset_jump
    assert pipe.on_odom(0.1, [0.1, 0, 0]).status is Status.RESET
    assert pipe.counters()['resets'] == 1
    assert len(pipe.landmarks()) == 0
    assert pipe.on_odom(0.12, [0.1, 0, 0]).status is Status.OK


def test_pose_includes_the_pending_increment():
    """Between marker frames the pose is the SLAM pose composed with the integrator's."""
    pipe = EkfSlamPipeline({'initial_pose': [1.0, 2.0, math.pi / 2]})
    pipe.on_odom(0.0, [0.5, 0.0, 0.0])
    for k in range(1, 51):
        pipe.on_odom(k * 0.02, [0.5, 0.0, 0.0])
    pose, cov = pipe.pose()
    # after 1 s at ~0.5 m/s heading +y (the velocity filter starts at 0 and converges)
    assert abs(pose[0] - 1.0) < 1e-9
    assert 2.3 < pose[1] < 2.5
    assert cov[1, 1] > cov[0, 0] * 0 and np.all(np.linalg.eigvalsh(cov) > 0)
    slam_x = pipe.slam.get_x()
    assert np.allclose(slam_x[:3], [1.0, 2.0, math.pi / 2])   # not yet applied to SLAM
    pipe.on_markers(1.0, [])
    assert np.allclose(pipe.slam.get_x()[:3], pose, atol=1e-9)


def test_student_classes_replace_the_package_ones():
    calls = []

    class CountingSlam(TurtlebotEkfSlam):
        def prediction(self, inc_t=0.0, u=None, Q=None):
            calls.append(1)
            return TurtlebotEkfSlam.prediction(self, inc_t, u, Q)

    pipe = EkfSlamPipeline(filter_classes={'TurtlebotEkfSlam': CountingSlam})
    pipe.on_odom(0.0, [0, 0, 0])
    pipe.on_markers(0.01, [])
    pipe.on_odom(0.02, [0, 0, 0])
    assert calls == [1]


def test_unknown_parameter_is_a_clear_error():
    with pytest.raises(ValueError, match='unknown EKF parameter'):
        merge_params({'gate_prob': 0.9})
    assert merge_params({})['gate_probability'] == DEFAULTS['gate_probability']
