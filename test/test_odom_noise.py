"""Unit tests of ar_markers_correction.core.odom_noise (no ROS)."""

import math

import numpy as np
import pytest

from ar_markers_correction.core.odom_noise import (OdomNoiseInjector, motion_jacobians,
                                                   motion_model, propagate_covariance,
                                                   twist_covariance)
from ar_markers_correction.core.transforms import planar_covariance_6x6


def run(inj, stamps, v, w):
    """Feed constant (or per-step) twists; return the list of results."""
    v = np.broadcast_to(v, np.shape(stamps))
    w = np.broadcast_to(w, np.shape(stamps))
    return [inj.step(t, a, b) for t, a, b in zip(stamps, v, w)]


def angle_diff(a, b):
    return (np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi


# -- the noise ---------------------------------------------------------------

def test_noise_standard_deviations():
    n = 5000
    inj = OdomNoiseInjector(seed=11)
    stamps = np.arange(n) * 0.02
    v_true = 0.2 + 0.1 * np.sin(stamps)
    w_true = -0.3 * np.cos(stamps)
    out = run(inj, stamps, v_true, w_true)
    ev = np.array([r.v for r in out]) - v_true
    ew = np.array([r.w for r in out]) - w_true
    # standard error of a std estimate ~ sigma / sqrt(2 n) = 1 %; tolerance 5 %:
    # a wrong sigma (0.08 instead of 0.07, 0.07 instead of 0.06) is > 14 % off
    assert abs(np.std(ev, ddof=1) - 0.07) < 0.05 * 0.07
    assert abs(np.std(ew, ddof=1) - 0.06) < 0.05 * 0.06
    assert abs(np.mean(ev)) < 4 * 0.07 / math.sqrt(n)
    assert abs(np.mean(ew)) < 4 * 0.06 / math.sqrt(n)
    assert abs(np.corrcoef(ev, ew)[0, 1]) < 4 / math.sqrt(n)


def test_zero_sigma_is_noise_free():
    inj = OdomNoiseInjector(sigma_v=0.0, sigma_w=0.0, seed=1)
    out = run(inj, [0.0, 0.02, 0.04], 0.3, 0.1)
    assert [(r.v, r.w) for r in out] == [(0.3, 0.1)] * 3
    np.testing.assert_allclose(out[-1].covariance, np.zeros((3, 3)))


def test_seeded_reproducibility():
    stamps = np.arange(200) * 0.02
    a = run(OdomNoiseInjector(seed=5), stamps, 0.3, 0.2)
    b = run(OdomNoiseInjector(seed=5), stamps, 0.3, 0.2)
    c = run(OdomNoiseInjector(seed=6), stamps, 0.3, 0.2)
    assert [(r.v, r.w, r.x, r.y, r.yaw) for r in a] == [(r.v, r.w, r.x, r.y, r.yaw) for r in b]
    assert a[-1].v != c[-1].v


# -- integration -------------------------------------------------------------

def test_pose_matches_an_independent_integration():
    rng = np.random.default_rng(2)
    stamps = np.cumsum(rng.uniform(0.005, 0.15, 1500))  # some steps over max_dt
    v_true = 0.4 * np.ones_like(stamps)
    w_true = 0.5 * np.sin(0.3 * stamps)
    inj = OdomNoiseInjector(seed=3, max_dt=0.1)
    out = run(inj, stamps, v_true, w_true)
    # independent: complex position, unwrapped heading, dt recomputed from the stamps
    pos, yaw = 0j, 0.0
    dts = np.r_[0.0, np.minimum(np.diff(stamps), 0.1)]
    for r, dt in zip(out, dts):
        pos += r.v * dt * complex(math.cos(yaw), math.sin(yaw))
        yaw += r.w * dt
        assert r.dt == pytest.approx(dt, abs=1e-15)
    last = out[-1]
    assert abs(complex(last.x, last.y) - pos) < 1e-9
    assert abs(angle_diff(last.yaw, yaw)) < 1e-12
    assert -math.pi < last.yaw <= math.pi
    assert abs(yaw) > 0.5  # the test did turn


def test_first_message_and_dt_capping():
    inj = OdomNoiseInjector(sigma_v=0.0, sigma_w=0.0, max_dt=0.1)
    r0 = inj.step(100.0, 1.0, 0.0)
    assert r0.dt == 0.0 and r0.pose.tolist() == [0.0, 0.0, 0.0] and not r0.reset
    r1 = inj.step(100.05, 1.0, 0.0)
    assert r1.dt == pytest.approx(0.05) and r1.x == pytest.approx(0.05)
    r2 = inj.step(101.05, 1.0, 0.0)  # a 1 s gap integrates over 0.1 s only
    assert r2.dt == 0.1 and r2.x == pytest.approx(0.15)
    assert inj.capped == 1
    r3 = inj.step(101.05, 1.0, 0.0)  # same stamp: no motion, no reset
    assert r3.dt == 0.0 and r3.x == pytest.approx(0.15) and not r3.reset


def test_reset_on_backwards_stamp():
    inj = OdomNoiseInjector(seed=4, initial_covariance=1e-4 * np.eye(3))
    run(inj, [0.0, 0.05, 0.1, 0.15], 0.5, 0.3)
    assert inj.pose[0] > 0
    r = inj.step(0.12, 0.5, 0.3)
    assert r.reset and r.dt == 0.0
    assert r.pose.tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_array_equal(r.covariance, 1e-4 * np.eye(3))
    assert inj.resets == 1
    r = inj.step(0.17, 0.5, 0.3)
    assert not r.reset and r.dt == pytest.approx(0.05)
    assert inj.steps == 6


def test_non_finite_input_is_refused_and_counted():
    inj = OdomNoiseInjector(seed=1)
    run(inj, [0.0, 0.02], 0.5, 0.1)
    pose, P, last = inj.pose, inj.covariance, inj.last_stamp
    assert inj.step(0.04, float('nan'), 0.1) is None
    assert inj.step(0.04, 0.5, float('inf')) is None
    assert inj.step(float('nan'), 0.5, 0.1) is None
    assert inj.step(0.04, None, 0.1) is None
    assert inj.rejected_non_finite == 4
    np.testing.assert_array_equal(inj.pose, pose)
    np.testing.assert_array_equal(inj.covariance, P)
    assert inj.last_stamp == last and inj.steps == 2


def test_bad_parameters():
    for kwargs in ({'sigma_v': -0.1}, {'sigma_w': float('nan')}, {'max_dt': 0.0},
                   {'max_dt': True}, {'initial_covariance': np.ones((2, 2))},
                   {'initial_covariance': -np.eye(3)}):
        with pytest.raises(ValueError, match=list(kwargs)[0]):
            OdomNoiseInjector(**kwargs)


# -- covariance --------------------------------------------------------------

def test_jacobians_match_finite_differences():
    pose = np.array([0.3, -0.2, 2.5])
    v, w, dt = 0.4, -0.7, 0.08
    A, W = motion_jacobians(pose, v, w, dt)
    h = 1e-6

    def f(p, a, b):
        return motion_model(p, a, b, dt)

    A_num = np.column_stack([(f(pose + h * e, v, w) - f(pose - h * e, v, w)) / (2 * h)
                             for e in np.eye(3)])
    W_num = np.column_stack([(f(pose, v + h, w) - f(pose, v - h, w)) / (2 * h),
                             (f(pose, v, w + h) - f(pose, v, w - h)) / (2 * h)])
    np.testing.assert_allclose(A, A_num, atol=1e-8)
    np.testing.assert_allclose(W, W_num, atol=1e-8)


def _monte_carlo_pose_covariance(v, w, dt, n_steps, n, seed):
    """Sample covariance of the pose after n_steps of the noisy process (n runs)."""
    rng = np.random.default_rng(seed)
    x = np.zeros(n)
    y = np.zeros(n)
    yaw = np.zeros(n)
    for _ in range(n_steps):
        nv = v + 0.07 * rng.standard_normal(n)
        nw = w + 0.06 * rng.standard_normal(n)
        x += nv * np.cos(yaw) * dt
        y += nv * np.sin(yaw) * dt
        yaw += nw * dt
    return np.cov(np.vstack([x, y, yaw]))


def _correlation(C):
    return C / np.sqrt(np.outer(np.diag(C), np.diag(C)))


def test_covariance_matches_monte_carlo():
    # 10 s at 20 Hz, turning: the heading error feeds the position error (A matters)
    dt, n_steps, v, w = 0.05, 200, 0.5, 0.3
    P_mc = _monte_carlo_pose_covariance(v, w, dt, n_steps, n=20000, seed=22)
    # 1. the propagation along the true trajectory: sampling error ~1 %
    P, pose = np.zeros((3, 3)), np.zeros(3)
    P_no_A = np.zeros((3, 3))
    for _ in range(n_steps):
        P = propagate_covariance(P, pose, v, w, dt, 0.07, 0.06)
        _, W = motion_jacobians(pose, v, w, dt)
        P_no_A = P_no_A + W @ np.diag([0.07 ** 2, 0.06 ** 2]) @ W.T  # A = I
        pose = motion_model(pose, v, w, dt)
    np.testing.assert_allclose(np.diag(P), np.diag(P_mc), rtol=0.04)
    np.testing.assert_allclose(_correlation(P), _correlation(P_mc), atol=0.02)
    # without the heading coupling of A the position variance is far too small
    assert np.all(np.diag(P_no_A)[:2] < 0.5 * np.diag(P_mc)[:2])
    # 2. the injector's own covariance, linearised along its noisy trajectory
    inj = OdomNoiseInjector(seed=21)
    P_inj = run(inj, np.arange(n_steps + 1) * dt, v, w)[-1].covariance
    np.testing.assert_allclose(np.diag(P_inj), np.diag(P_mc), rtol=0.10)
    np.testing.assert_allclose(_correlation(P_inj), _correlation(P_mc), atol=0.05)


def test_ros_covariances():
    P = np.arange(9.0).reshape(3, 3)
    c = np.reshape(planar_covariance_6x6(P, 0.0), (6, 6))
    assert c[0, 0] == 0 and c[0, 1] == 1 and c[0, 5] == 2 and c[5, 5] == 8 and c[1, 5] == 5
    assert c[2, 2] == 0 and c.shape == (6, 6)
    t = np.reshape(planar_covariance_6x6(twist_covariance(0.07, 0.06), 0.0), (6, 6))
    assert t[0, 0] == pytest.approx(0.0049) and t[5, 5] == pytest.approx(0.0036)
    assert np.count_nonzero(t) == 2
