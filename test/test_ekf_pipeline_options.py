"""The EKF pipeline's options for other robots' odometry and sensors (all off by default).

``odom_twist_hold``, ``odom_delay``, ``odom_twist_scale``, ``integrator_noise: velocity``,
``measurement_cov_frame: ray`` and ``lost_robot_inflation`` (docs/decisions.md), each
against a hand computation. They were added for the MRCLAM data (commanded velocities of an
iRobot Create, a range/bearing camera); the defaults keep the TurtleBot behaviour, which the
other test files hold.
"""
import math

import numpy as np
import pytest

from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.pipeline import DEFAULTS, EkfSlamPipeline

STILL = [1e-6, 1e-6, 1e-6]


def drive(pipe, stamps, twists, pose=(0.0, 0.0, 0.0)):
    for t, tw in zip(stamps, twists):
        pipe.on_odom(t, tw, pose)


def test_defaults_are_off():
    assert DEFAULTS['odom_twist_hold'] == 'previous'
    assert DEFAULTS['odom_delay'] == 0.0
    assert list(DEFAULTS['odom_twist_scale']) == [1.0, 1.0, 1.0]
    assert DEFAULTS['integrator_noise'] == 'twist'
    assert DEFAULTS['measurement_cov_frame'] == 'base'
    assert DEFAULTS['lost_robot_inflation'] == 0.0


@pytest.mark.parametrize('hold, expected', [('previous', 0.0), ('next', 1.0)])
def test_twist_hold(hold, expected):
    """v = 1 m/s at t = 0 s, then 0 at t = 1 s: a command holds until the next one."""
    pipe = EkfSlamPipeline({'odom_twist_hold': hold, 'max_dt': 2.0, 'velocity_R': STILL})
    drive(pipe, [0.0, 1.0], [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert pipe.pose()[0][0] == pytest.approx(expected, abs=1e-4)


def test_delay_shifts_the_odometry_time_and_frames_wait_for_it():
    pipe = EkfSlamPipeline({'odom_delay': 0.5, 'odom_twist_hold': 'next', 'max_dt': 2.0,
                            'velocity_R': STILL, 'min_sightings': 1, 'init_min_fraction': 0.0})
    drive(pipe, [10.0, 11.0], [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert pipe.odom_time() == 11.5
    assert pipe.pose()[0][0] == pytest.approx(1.0, abs=1e-4)
    # a frame at 11.7 s is newer than the shifted odometry: it waits for the next message
    assert pipe.on_markers(11.7, [(5, [2.0, 0.0], np.eye(2) * 1e-4)]).status is Status.QUEUED
    res = pipe.on_odom(11.3, [1.0, 0.0, 0.0], (0.0, 0.0, 0.0))       # acts at 11.8 s
    assert res.applied == ((11.7, Status.OK),)
    # seen 2 m ahead at 11.7 s, where the robot is at 1.2 m (1 m at 11.5 s, then 1 m/s)
    assert pipe.landmarks()[5][0][0] == pytest.approx(3.2, abs=1e-3)


def test_twist_scale():
    pipe = EkfSlamPipeline({'odom_twist_scale': [0.5, 1.0, 2.0], 'velocity_R': STILL,
                            'odom_twist_hold': 'next'})
    t = np.arange(0.0, 1.001, 0.01)
    drive(pipe, t, [[0.2, 0.0, 0.1]] * t.size)
    x = pipe.pose()[0]
    assert x[2] == pytest.approx(0.2 * 1.0, abs=1e-6)          # 2 × 0.1 rad/s × 1 s
    arc = 0.1 * 1.0                                             # 0.5 × 0.2 m/s × 1 s
    assert math.hypot(x[0], x[1]) == pytest.approx(arc * math.sin(0.1) / 0.1, abs=1e-4)


@pytest.mark.parametrize('rate', [20.0, 200.0])
def test_velocity_noise_density_independent_of_rate(rate):
    """σ = a|v| + b of the 1 s average: var(Δx) over T = σ² τ T, var(Δψ) = σw² τ T."""
    a, b, aw, bw, tau, T, v, w = 0.5, 0.01, 0.05, 0.04, 1.0, 4.0, 0.2, 0.0
    pipe = EkfSlamPipeline({'integrator_noise': 'velocity', 'twist_sigma_linear': [a, 0.0, aw],
                            'twist_sigma_constant': [b, 0.01, bw],
                            'twist_noise_averaging': tau, 'velocity_R': STILL,
                            'odom_twist_hold': 'next', 'initial_pose_sigma': [0.0, 0.0, 0.0]})
    t = np.arange(0.0, T + 0.5 / rate, 1.0 / rate)
    drive(pipe, t, [[v, 0.0, w]] * t.size)
    P = pipe.pose()[1]
    assert P[0, 0] == pytest.approx((a * v + b) ** 2 * tau * T, rel=1e-3)
    assert P[2, 2] == pytest.approx((aw * abs(w) + bw) ** 2 * tau * T, rel=1e-3)
    # the heading error spreads sideways: var(Δy) = σw² τ v² T³ / 3 (+ the lateral σ)
    expected_y = (bw ** 2 * tau * v ** 2 * T ** 3 / 3.0) + 0.01 ** 2 * tau * T
    assert P[1, 1] == pytest.approx(expected_y, rel=0.05)


def test_ray_covariance_rotates_along_the_line_of_sight():
    pipe = EkfSlamPipeline({'measurement_cov_frame': 'ray', 'measurement_sigma_floor': 0.0})
    along, across = 0.3 ** 2, 0.02 ** 2
    cov = np.diag([along, across])
    assert np.allclose(pipe.measurement_covariance(cov, [3.0, 0.0]), cov)
    assert np.allclose(pipe.measurement_covariance(cov, [0.0, 2.0]), np.diag([across, along]))
    R = pipe.measurement_covariance(cov, [1.0, 1.0])             # 45°
    assert np.allclose(R, 0.5 * np.array([[along + across, along - across],
                                          [along - across, along + across]]))
    u = np.array([1.0, 1.0]) / math.sqrt(2.0)
    assert u.dot(R).dot(u) == pytest.approx(along)
    base = EkfSlamPipeline({'measurement_sigma_floor': 0.0})
    assert np.allclose(base.measurement_covariance(cov, [1.0, 1.0]), cov)


def lost_robot(params):
    """Two landmarks mapped, then the heading made 0.3 rad wrong with σ 0.01 rad."""
    p = {'min_sightings': 1, 'init_min_fraction': 0.0, 'velocity_R': STILL,
         'measurement_sigma_floor': 0.01}
    p.update(params)
    pipe = EkfSlamPipeline(p)
    R = np.eye(2) * 1e-4
    pipe.on_odom(0.0, [0.0, 0.0, 0.0], (0.0, 0.0, 0.0))
    pipe.on_odom(0.1, [0.0, 0.0, 0.0], (0.0, 0.0, 0.0))
    pipe.on_markers(0.1, [(1, [3.0, 0.0], R), (2, [3.0, 1.0], R)])
    pipe.slam.x[2] = 0.3
    P = pipe.slam.get_P()
    P[2, 2] = 1e-4
    pipe.slam.P = P
    pipe.on_odom(0.2, [0.0, 0.0, 0.0], (0.0, 0.0, 0.0))
    pipe.on_markers(0.2, [(1, [3.0, 0.0], R), (2, [3.0, 1.0], R)])
    return pipe


def test_lost_robot_inflation_recovers_a_frame_the_gate_rejects():
    off = lost_robot({})
    assert off.counters()['gated'] == 2 and off.counters()['updates'] == 0
    assert off.slam.x[2] == pytest.approx(0.3)
    on = lost_robot({'lost_robot_inflation': 1.0, 'lost_robot_max_tries': 20})
    assert on.counters()['lost_robot_inflations'] > 0
    assert on.counters()['updates'] >= 1
    assert abs(on.slam.x[2]) < 0.1
    assert np.all(np.linalg.eigvalsh(on.slam.get_P()) > -1e-12)


def test_lost_robot_inflation_needs_two_landmarks_and_stops_at_the_cap():
    one = lost_robot({'lost_robot_inflation': 1.0, 'lost_robot_min_markers': 3})
    assert one.counters()['lost_robot_inflations'] == 0
    capped = lost_robot({'lost_robot_inflation': 1.0, 'lost_robot_max_tries': 50,
                         'lost_robot_max_sigma': [2.0, 0.02]})
    assert math.sqrt(capped.slam.get_P()[2, 2]) <= 0.02
    assert capped.counters()['lost_robot_inflations'] <= 2


@pytest.mark.parametrize('key, value', [('odom_twist_hold', 'later'),
                                        ('integrator_noise', 'white'),
                                        ('measurement_cov_frame', 'camera'),
                                        ('odom_twist_scale', [1.0, 1.0])])
def test_bad_option_values_are_clear_errors(key, value):
    with pytest.raises(ValueError, match=key):
        EkfSlamPipeline({key: value})
