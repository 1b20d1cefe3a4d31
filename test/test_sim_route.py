"""Unit tests of ar_markers_correction.sim.route (ROS-free; no roscore): the true trajectory of
the route follower on the bundled worlds (integral of the twist, closed laps, limits, duration
and laps)."""

import math
import os

import numpy as np
import pytest

from ar_markers_correction.sim import route
from ar_markers_correction.sim import simulator as sim
from ar_markers_correction.sim.world import load_world

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORLDS = os.path.join(ROOT, 'config', 'worlds')
CIRS = os.path.join(WORLDS, 'cirs_real.yaml')
GAZEBO = os.path.join(WORLDS, 'gazebo_sim.yaml')


@pytest.fixture(scope='module')
def cirs():
    return load_world(CIRS)


@pytest.fixture(scope='module')
def gazebo():
    return load_world(GAZEBO)


@pytest.fixture(scope='module')
def cirs_run(cirs):
    return sim.simulate(cirs, seed=7)


@pytest.fixture(scope='module')
def gazebo_run(gazebo):
    return sim.simulate(gazebo, seed=7)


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
        nxt = route.arc_step(run.pose[k, 0], run.pose[k, 1], run.pose[k, 2],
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
    polyline = route._Route(world.waypoints)
    d = [np.min(np.hypot(*(polyline.xy - p).T)) for p in run.pose[::10, :2]]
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
        route.follow_route(cirs, laps=None, duration=None)
    with pytest.raises(ValueError):
        route.follow_route(cirs, laps=0)
    with pytest.raises(ValueError):
        route.follow_route(cirs, laps=1, duration=-1.0)
