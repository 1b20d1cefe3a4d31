"""``frame_update: joint`` (filters/joint_update.py): a frame's sightings in one stacked update.

Checked against independent computations: the textbook stacked Kalman update with Jacobians
by central finite differences of a measurement function written here and the Joseph form;
the sequential updates where the model is linear (the heading known exactly); each sighting's
gate against its own ``z^T S_kk^{-1} z`` at the state before the frame; the vectorised path
against the one through the overridable hooks; and a seeded simulated run through the
pipeline against the sequential run and the truth.
"""
import math

import numpy as np
import pytest

from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.core.pipeline_runner import arrival_order, ekf_inputs
from ar_markers_correction.datasets import bundled
from ar_markers_correction.filters import TurtlebotEkfSlam
from ar_markers_correction.sim import simulator
from ar_markers_correction.sim.world import load_world

K_LANDMARKS = 8
R_SIGHT = np.diag([0.03 ** 2, 0.02 ** 2])


def random_filter(seed, k=K_LANDMARKS, heading_known=False):
    rng = np.random.RandomState(seed)
    n = 3 + 2 * k
    x = np.concatenate([[0.4, -0.2, 0.7], rng.uniform(-4.0, 4.0, 2 * k)])
    M = rng.randn(n, n)
    P = 1e-2 * (M.dot(M.T) / n + 0.1 * np.eye(n))
    if heading_known:
        P[2, :] = P[:, 2] = 0.0
    return x, P, rng


def h_of(state, s):
    """Landmark ``s`` in the robot frame: R(psi)^T (l - p), written independently."""
    p, psi = state[:2], state[2]
    lm = state[3 + 2 * s:5 + 2 * s]
    c, sn = math.cos(psi), math.sin(psi)
    return np.array([[c, sn], [-sn, c]]).dot(lm - p)


def fd_jacobian(state, s, eps=1e-6):
    J = np.zeros((2, state.shape[0]))
    for i in range(state.shape[0]):
        d = np.zeros_like(state)
        d[i] = eps
        J[:, i] = (h_of(state + d, s) - h_of(state - d, s)) / (2.0 * eps)
    return J


def sightings(x, rng, ss, sigma=0.01):
    return [h_of(x, s) + sigma * rng.randn(2) for s in ss]


def filt(x, P, mode):
    f = TurtlebotEkfSlam(x, P)
    f.frame_update = mode
    return f


def test_joint_is_the_stacked_kalman_update_with_finite_difference_jacobians():
    x, P, rng = random_filter(1)
    ss = [0, 2, 3, 5, 7]
    ys = sightings(x, rng, ss)
    f = filt(x, P, 'joint')
    decisions = f.update_batch(ys, [R_SIGHT] * len(ss), ss)
    assert all(d.accepted for d in decisions)
    H = np.vstack([fd_jacobian(x, s) for s in ss])
    R = np.kron(np.eye(len(ss)), R_SIGHT)
    z = np.concatenate([y - h_of(x, s) for y, s in zip(ys, ss)])
    K = P.dot(H.T).dot(np.linalg.inv(H.dot(P).dot(H.T) + R))
    I_KH = np.eye(x.shape[0]) - K.dot(H)
    np.testing.assert_allclose(f.get_x(), x + K.dot(z), atol=1e-8)
    np.testing.assert_allclose(f.get_P(), I_KH.dot(P).dot(I_KH.T) + K.dot(R).dot(K.T),
                               atol=1e-10)
    assert np.array_equal(f.get_P(), f.get_P().T)


def test_joint_equals_sequential_where_the_model_is_linear():
    x, P, rng = random_filter(2, heading_known=True)    # psi fixed: h linear in the rest
    ss = list(range(K_LANDMARKS))
    ys = sightings(x, rng, ss)
    joint, seq = filt(x, P, 'joint'), filt(x, P, 'sequential')
    joint.update_batch(ys, [R_SIGHT] * len(ss), ss)
    seq.update_batch(ys, [R_SIGHT] * len(ss), ss)
    np.testing.assert_allclose(joint.get_x(), seq.get_x(), atol=1e-10)
    np.testing.assert_allclose(joint.get_P(), seq.get_P(), atol=1e-12)
    # and with the heading uncertain they differ, by the relinearisation only
    x, P, rng = random_filter(2)
    ys = sightings(x, rng, ss)
    joint, seq = filt(x, P, 'joint'), filt(x, P, 'sequential')
    joint.update_batch(ys, [R_SIGHT] * len(ss), ss)
    seq.update_batch(ys, [R_SIGHT] * len(ss), ss)
    diff = np.abs(joint.get_x() - seq.get_x()).max()
    assert 1e-9 < diff < 0.02


def test_each_sighting_is_gated_on_its_own_block_at_the_state_before_the_frame():
    x, P, rng = random_filter(3)
    ss = [1, 4, 6]
    ys = sightings(x, rng, ss)
    ys[1] = ys[1] + np.array([1.5, -1.0])               # an outlier
    f = filt(x, P, 'joint')
    decisions = f.update_batch(ys, [R_SIGHT] * 3, ss)
    assert [d.accepted for d in decisions] == [True, False, True]
    assert decisions[1].reason == 'gated'
    for d, y, s in zip(decisions, ys, ss):
        Hs = fd_jacobian(x, s)
        z = y - h_of(x, s)
        d2 = z.dot(np.linalg.solve(Hs.dot(P).dot(Hs.T) + R_SIGHT, z))
        assert d.mahalanobis_sq == pytest.approx(d2, rel=1e-6)
    inliers = filt(x, P, 'joint')
    inliers.update_batch([ys[0], ys[2]], [R_SIGHT] * 2, [ss[0], ss[2]])
    np.testing.assert_allclose(f.get_x(), inliers.get_x(), atol=1e-12)
    np.testing.assert_allclose(f.get_P(), inliers.get_P(), atol=1e-14)
    assert f.counts['gated'] == 1 and f.counts['accepted'] == 2


def test_non_finite_sightings_are_refused_and_the_others_applied():
    x, P, rng = random_filter(4)
    ss = [0, 3, 5]
    ys = sightings(x, rng, ss)
    bad = list(ys)
    bad[1] = np.array([np.nan, 1.0])
    f = filt(x, P, 'joint')
    decisions = f.update_batch(bad, [R_SIGHT] * 3, ss)
    assert [d.reason for d in decisions] == ['accepted', 'non_finite', 'accepted']
    ref = filt(x, P, 'joint')
    ref.update_batch([ys[0], ys[2]], [R_SIGHT] * 2, [0, 5])
    np.testing.assert_allclose(f.get_x(), ref.get_x(), atol=1e-12)
    assert np.all(np.isfinite(f.get_P()))


class OwnResidual(TurtlebotEkfSlam):
    """A student's subclass: its own hook, the same numbers (the generic path)."""

    def residual(self, y, h):
        return TurtlebotEkfSlam.residual(self, y, h)


@pytest.mark.parametrize('fej', [False, True])
def test_the_vectorised_path_equals_the_hooks_path(fej):
    x, P, rng = random_filter(5)
    ss = [7, 0, 2, 5]
    out = []
    for cls in (TurtlebotEkfSlam, OwnResidual):
        f = cls(x, P)
        f.frame_update = 'joint'
        f.first_estimate_jacobians = fej
        if fej:      # first estimates and a predicted pose apart from the current ones
            f._robot_prior = x[:3] + np.array([0.05, -0.03, 0.02])
            for j in list(f._first)[::2]:
                f._first[j] = f._first[j] + np.array([0.04, 0.02])
        d = f.update_batch(sightings(x, np.random.RandomState(9), ss), [R_SIGHT] * 4, ss)
        out.append((f, [e.mahalanobis_sq for e in d]))
    (a, da), (b, db) = out
    np.testing.assert_allclose(a.get_x(), b.get_x(), atol=1e-12)
    np.testing.assert_allclose(a.get_P(), b.get_P(), atol=1e-14)
    np.testing.assert_allclose(da, db, rtol=1e-10)


@pytest.fixture(scope='module')
def inputs():
    world = load_world(bundled.path('config/worlds/cirs_real.yaml'))
    return world, simulator.simulate(world, seed=21, duration=40.0)


def run(events, mode):
    ekf = EkfSlamPipeline({'frame_update': mode})
    for kind, msg in events:
        (ekf.on_odom if kind == 'odom' else ekf.on_markers)(*msg)
    return ekf


def test_a_simulated_run_with_joint_updates_tracks_the_sequential_run(inputs):
    world, sim = inputs
    odom, frames = ekf_inputs(sim, t0=100.0, seed=4)
    events = arrival_order(odom, frames, np.zeros(len(frames)))
    seq, joint = run(events, 'sequential'), run(events, 'joint')
    assert joint.counters()['updates'] > 200
    assert abs(joint.counters()['updates'] - seq.counters()['updates']) <= 3
    assert joint.landmark_count() == seq.landmark_count()
    pa, pb = seq.pose()[0], joint.pose()[0]
    assert math.hypot(*(pa[:2] - pb[:2])) < 1e-4        # measured 4e-6 m
    ma, mb = seq.landmarks(), joint.landmarks()
    for mid in ma:
        assert np.linalg.norm(ma[mid][0] - mb[mid][0]) < 1e-4      # measured <= 1e-5 m
    assert not np.array_equal(pa, pb)          # the joint update did run


def test_joint_with_the_invariant_filter_is_refused():
    with pytest.raises(ValueError, match='frame_update joint'):
        EkfSlamPipeline({'frame_update': 'joint', 'slam_filter': 'invariant'})
