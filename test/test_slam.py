"""Tests of filters.slam (TurtlebotEkfSlam)."""
import math

import numpy as np
import pytest

from ar_markers_correction.filters import (TurtlebotEkfSlam, apply_symmetric_lowrank,
                                           chi2_threshold, wrap_angle)
from numdiff import numerical_jacobian

# CIRS test environment of the thesis, in metres (SPEC).
CIRS_LANDMARKS = np.array([[0.13, 0.0], [1.23, 0.60], [2.76, 0.76],
                           [1.04, 1.87], [0.0, 2.68], [2.45, 2.73]])


def random_slam(rng, k, gate_probability=None, scale=0.01):
    """A filter with k landmarks, a random state and a random SPD covariance."""
    n = 3 + 2 * k
    x = np.concatenate([rng.uniform(-2, 2, 2), [rng.uniform(-math.pi, math.pi)],
                        rng.uniform(-5, 5, 2 * k)])
    M = rng.randn(n, n)
    P = scale * (M.dot(M.T) / n + 0.1 * np.eye(n))
    return TurtlebotEkfSlam(x, P, gate_probability=gate_probability)


def clone(f):
    g = TurtlebotEkfSlam(f.get_x(), f.get_P(), gate_probability=f.gate_probability)
    assert np.array_equal(g.P, f.P)
    return g


def true_motion(pose, u):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([pose[0] + c * u[0] - s * u[1], pose[1] + s * u[0] + c * u[1],
                     wrap_angle(pose[2] + u[2])])


def true_observation(pose, landmark):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = landmark - pose[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


# ---------------------------------------------------------------- Jacobians
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_motion_jacobians_against_finite_differences(seed):
    rng = np.random.RandomState(seed)
    f = random_slam(rng, 3)
    x0 = f.get_x()
    u = np.array([0.3, -0.1, 0.2]) * rng.uniform(0.5, 2)

    def f_of_x(x):
        f.x = x
        return f.calculate_f(0.0, u)

    A_num = numerical_jacobian(f_of_x, x0)
    f.x = x0.copy()
    np.testing.assert_allclose(f.calculate_A(0.0, u), A_num, atol=1e-8)
    # the thesis' printed last row "1 1" is a typo: the landmark block is I
    np.testing.assert_array_equal(f.calculate_A(0.0, u)[3:, 3:], np.eye(6))

    def f_of_noise(n):  # the noise adds to the increment
        return f.calculate_f(0.0, u + n)

    np.testing.assert_allclose(f.calculate_W(0.0, u),
                               numerical_jacobian(f_of_noise, np.zeros(3)), atol=1e-8)
    assert f.calculate_W(0.0, u).shape == (9, 3)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_observation_jacobian_against_finite_differences(seed):
    rng = np.random.RandomState(seed)
    f = random_slam(rng, 4)
    x0 = f.get_x()
    for s in range(4):
        def h_of_x(x):
            f.x = x
            return f.calculate_h(s)

        H_num = numerical_jacobian(h_of_x, x0)
        f.x = x0.copy()
        np.testing.assert_allclose(f.calculate_H(s), H_num, atol=1e-8)


def test_observation_matches_thesis_expanded_form():
    rng = np.random.RandomState(5)
    f = random_slam(rng, 2)
    x, y, psi, lx, ly = f.x[0], f.x[1], f.x[2], f.x[5], f.x[6]
    c, s = math.cos(psi), math.sin(psi)
    thesis = [-c * x - s * y + c * lx + s * ly, s * x - c * y - s * lx + c * ly]
    np.testing.assert_allclose(f.calculate_h(1), thesis, atol=1e-12)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_augmentation_jacobians_against_finite_differences(seed):
    rng = np.random.RandomState(seed)
    f = random_slam(rng, 1)
    x0 = f.get_x()
    y_ = rng.uniform(-3, 3, 2)

    def g_of_pose(pose):
        f.x = np.concatenate([pose, x0[3:]])
        return f.calculate_g(y_)

    G_R_num = numerical_jacobian(g_of_pose, x0[:3])
    f.x = x0.copy()
    np.testing.assert_allclose(f.calculate_G_R(y_), G_R_num, atol=1e-8)
    np.testing.assert_allclose(f.calculate_G_y(y_),
                               numerical_jacobian(f.calculate_g, y_), atol=1e-8)
    # g is the inverse of h: seeing the new landmark again gives y_ back
    g = f.calculate_g(y_)
    np.testing.assert_allclose(true_observation(x0[:3], g), y_, atol=1e-12)


def test_augmentation_against_independent_computation():
    rng = np.random.RandomState(11)
    f = random_slam(rng, 3)
    x0, P0 = f.get_x(), f.get_P()
    n = x0.shape[0]
    y_ = np.array([1.2, -0.4])
    R = np.array([[0.003, 0.001], [0.001, 0.002]])

    def aug(v):  # [x; y_] -> [x; g(x, y_)]
        xx, yy = v[:n], v[n:]
        pose = xx[:3]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return np.concatenate([xx, [pose[0] + c * yy[0] - s * yy[1],
                                    pose[1] + s * yy[0] + c * yy[1]]])

    J = numerical_jacobian(aug, np.concatenate([x0, y_]))
    joint = np.zeros((n + 2, n + 2))
    joint[:n, :n] = P0
    joint[n:, n:] = R
    P_expected = J @ joint @ J.T
    s = f.state_augmentation(y_, R)
    assert s == 3 and f.num_landmarks == 4
    np.testing.assert_allclose(f.x, aug(np.concatenate([x0, y_])), atol=1e-12)
    np.testing.assert_allclose(f.P, P_expected, atol=1e-9)
    # P_LL and P_LR written out as in the thesis, computed here
    c, sn = math.cos(x0[2]), math.sin(x0[2])
    G_R = np.array([[1, 0, -sn * y_[0] - c * y_[1]], [0, 1, c * y_[0] - sn * y_[1]]])
    G_y = np.array([[c, -sn], [sn, c]])
    np.testing.assert_allclose(f.P[n:, n:], G_R @ P0[:3, :3] @ G_R.T + G_y @ R @ G_y.T,
                               atol=1e-14)
    np.testing.assert_allclose(f.P[n:, :n], G_R @ P0[:3, :], atol=1e-14)
    assert np.array_equal(f.P, f.P.T)
    assert not f.normalize_angle[n:].any() and f.normalize_angle[2]


def test_augmentation_refuses_non_finite():
    rng = np.random.RandomState(1)
    f = random_slam(rng, 2)
    x0, P0 = f.get_x(), f.get_P()
    assert f.state_augmentation([float('nan'), 1.0], np.eye(2)) is None
    assert f.state_augmentation([1.0, 1.0], np.diag([float('inf'), 1.0])) is None
    assert f.counts['augmentation_non_finite'] == 2
    np.testing.assert_array_equal(f.x, x0)
    np.testing.assert_array_equal(f.P, P0)


# ---------------------------------------------------------------- structured == dense
@pytest.mark.parametrize('seed', range(4))
def test_structured_prediction_equals_dense(seed):
    rng = np.random.RandomState(seed)
    f = random_slam(rng, 60)
    g = clone(f)
    for _ in range(3):
        u = rng.randn(3) * [0.2, 0.05, 0.3]
        M = rng.randn(3, 3)
        Q = 1e-3 * (M @ M.T + 0.1 * np.eye(3))
        assert f.prediction(0.1, u, Q) and g.prediction_dense(0.1, u, Q)
        np.testing.assert_allclose(f.x, g.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(f.P, g.P, rtol=0, atol=1e-9)
        assert np.array_equal(f.P, f.P.T)


@pytest.mark.parametrize('seed', range(4))
def test_structured_update_equals_dense(seed):
    rng = np.random.RandomState(seed)
    f = random_slam(rng, 60, gate_probability=0.99)
    g = clone(f)
    for s in rng.choice(60, size=5, replace=False):
        y = f.calculate_h(s) + 0.05 * rng.randn(2)
        M = rng.randn(2, 2)
        R = 1e-3 * (M @ M.T + 0.5 * np.eye(2))
        d_f = f.update(y, R, s)
        d_g = g.update_dense(y, R, s)
        assert d_f.accepted == d_g.accepted and d_f.reason == d_g.reason
        assert d_f.mahalanobis_sq == pytest.approx(d_g.mahalanobis_sq, rel=1e-9)
        np.testing.assert_allclose(f.x, g.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(f.P, g.P, rtol=0, atol=1e-9)
        assert np.array_equal(f.P, f.P.T)
    assert f.counts['accepted'] >= 1


def test_update_batch_equals_sequential_updates():
    rng = np.random.RandomState(21)
    f = random_slam(rng, 30, gate_probability=0.99)
    seq, dense = clone(f), clone(f)
    ss = [3, 17, 3, 29, 0, 8]
    ys = [f.calculate_h(s) + 0.03 * rng.randn(2) for s in ss]
    ys[4] = ys[4] + [5.0, -5.0]  # an outlier the gate rejects
    Rs = [np.diag(rng.uniform(1e-4, 1e-3, 2)) for _ in ss]
    batch = f.update_batch(ys, Rs, ss)
    one_by_one = [seq.update(y, R, s) for y, R, s in zip(ys, Rs, ss)]
    reference = [dense.update_dense(y, R, s) for y, R, s in zip(ys, Rs, ss)]
    assert [d.reason for d in batch] == ['accepted'] * 4 + ['gated', 'accepted']
    for a, b, c in zip(batch, one_by_one, reference):
        assert a.accepted == b.accepted == c.accepted
        assert a.mahalanobis_sq == pytest.approx(b.mahalanobis_sq, rel=1e-9)
        assert a.mahalanobis_sq == pytest.approx(c.mahalanobis_sq, rel=1e-9)
    for other in (seq, dense):
        np.testing.assert_allclose(f.x, other.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(f.P, other.P, rtol=0, atol=1e-9)
    assert np.array_equal(f.P, f.P.T)
    assert list(f.gate_log) == batch
    assert f.last_gate == batch[-1]


def test_update_batch_empty_and_argument_errors():
    rng = np.random.RandomState(2)
    f = random_slam(rng, 3)
    x0, P0 = f.get_x(), f.get_P()
    assert f.update_batch([], [], []) == []
    with pytest.raises(ValueError):
        f.update_batch([[0.0, 0.0]], [], [0])
    with pytest.raises(IndexError):  # validated before any change
        f.update_batch([[0.0, 0.0], [0.0, 0.0]], [np.eye(2)] * 2, [0, 3])
    with pytest.raises(IndexError):
        f.update([0.0, 0.0], np.eye(2), -1)
    with pytest.raises(IndexError):
        f.update([0.0, 0.0], np.eye(2))
    with pytest.raises(IndexError):
        f.update_dense([0.0, 0.0], np.eye(2), 3)
    np.testing.assert_array_equal(f.x, x0)
    np.testing.assert_array_equal(f.P, P0)


@pytest.mark.parametrize('n, block', [(7, 3), (50, 16), (203, 64), (64, 64), (5, 192)])
def test_apply_symmetric_lowrank(n, block):
    rng = np.random.RandomState(n)
    M = rng.randn(n, n)
    P = M @ M.T
    K, b = rng.randn(n, 2), rng.randn(n, 2)
    G, H = np.hstack([K, b]), -np.hstack([b, K])
    expected = P + G @ H.T
    apply_symmetric_lowrank(P, G, H, block=block)
    np.testing.assert_allclose(P, expected, rtol=0, atol=1e-12)
    assert np.array_equal(P, P.T)


# ---------------------------------------------------------------- gating
def _filter_and_innovation_covariance(rng, s, R):
    f = random_slam(rng, 5)
    H = f.calculate_H(s)
    return f, H @ f.P @ H.T + R


@pytest.mark.parametrize('p, threshold', [(0.99, 9.210), (0.95, 5.991)])
def test_gate_accepts_just_below_and_rejects_just_above(p, threshold):
    rng = np.random.RandomState(8)
    R = np.diag([0.002, 0.001])
    for direction in ([1.0, 0.0], [0.6, -0.8], [-1.0, 2.0]):
        f, Z = _filter_and_innovation_covariance(rng, 2, R)
        f.gate_probability = p
        e = np.asarray(direction) / np.linalg.norm(direction)
        L = np.linalg.cholesky(Z)
        for d2, accepted in ((threshold - 0.01, True), (threshold + 0.01, False)):
            g = clone(f)
            g.gate_probability = p
            y = g.calculate_h(2) + math.sqrt(d2) * L @ e
            x0, P0 = g.get_x(), g.get_P()
            d = g.update(y, R, 2)
            assert d.accepted is accepted
            assert d.reason == ('accepted' if accepted else 'gated')
            assert d.mahalanobis_sq == pytest.approx(d2, rel=1e-9)
            assert d.threshold == pytest.approx(threshold, abs=1e-3) and d.dof == 2
            if not accepted:
                np.testing.assert_array_equal(g.x, x0)
                np.testing.assert_array_equal(g.P, P0)
            else:
                assert not np.array_equal(g.x, x0)


def test_default_gate_is_99_percent_and_counts_decisions():
    rng = np.random.RandomState(3)
    f = random_slam(rng, 2)
    f = TurtlebotEkfSlam(f.x, f.P)
    assert f.gate_probability == 0.99
    f.update(f.calculate_h(0), np.eye(2) * 1e-3, 0)
    f.update(f.calculate_h(1) + [50.0, 0.0], np.eye(2) * 1e-3, 1)
    assert f.counts['accepted'] == 1 and f.counts['gated'] == 1
    assert [d.reason for d in f.gate_log] == ['accepted', 'gated']
    assert f.gate_log[0].mahalanobis_sq == pytest.approx(0.0, abs=1e-20)


# ---------------------------------------------------------------- refusals
@pytest.mark.parametrize('y, R', [
    ([float('nan'), 0.0], np.eye(2) * 1e-3),
    ([0.0, 0.0], np.diag([float('inf'), 1e-3])),
    ([1e300, 1e300], np.eye(2) * 1e-3),            # d^2 overflows
])
@pytest.mark.parametrize('dense', [False, True])
def test_non_finite_update_refused(y, R, dense):
    rng = np.random.RandomState(9)
    f = random_slam(rng, 4)
    x0, P0 = f.get_x(), f.get_P()
    d = (f.update_dense if dense else f.update)(y, R, 1)
    assert not d.accepted and d.reason == 'non_finite'
    assert f.counts['non_finite'] == 1
    np.testing.assert_array_equal(f.x, x0)
    np.testing.assert_array_equal(f.P, P0)


def test_singular_update_refused():
    f = TurtlebotEkfSlam(np.array([0, 0, 0, 1.0, 1.0]), np.zeros((5, 5)))
    d = f.update([1.0, 1.0], np.zeros((2, 2)), 0)
    assert not d.accepted and d.reason == 'singular'
    np.testing.assert_array_equal(f.x, [0, 0, 0, 1.0, 1.0])


def test_non_finite_prediction_refused():
    rng = np.random.RandomState(9)
    f = random_slam(rng, 4)
    x0, P0 = f.get_x(), f.get_P()
    assert f.prediction(0.0, [float('nan'), 0, 0], np.eye(3)) is False
    assert f.prediction(0.0, [0.1, 0, 0], np.diag([0, float('inf'), 0])) is False
    assert f.prediction_dense(0.0, [float('nan'), 0, 0], np.eye(3)) is False
    assert f.counts['prediction_non_finite'] == 3
    np.testing.assert_array_equal(f.x, x0)
    np.testing.assert_array_equal(f.P, P0)


# ---------------------------------------------------------------- state handling
@pytest.mark.parametrize('dense', [False, True])
def test_heading_is_wrapped(dense):
    f = TurtlebotEkfSlam(np.array([0.0, 0.0, 3.1]), np.eye(3) * 1e-4)
    predict = f.prediction_dense if dense else f.prediction
    predict(0.0, [0.1, 0.0, 0.1], np.eye(3) * 1e-6)
    assert f.x[2] == pytest.approx(3.2 - 2 * math.pi)
    for _ in range(100):
        predict(0.0, [0.1, 0.0, 0.3], np.eye(3) * 1e-6)
        assert -math.pi <= f.x[2] < math.pi
    f2 = TurtlebotEkfSlam(np.array([0.0, 0.0, 7.0]), np.eye(3))
    assert f2.x[2] == pytest.approx(7.0 - 2 * math.pi)


def test_accessors_return_copies():
    rng = np.random.RandomState(4)
    f = random_slam(rng, 3)
    assert f.num_landmarks == 3
    pose, P_pose = f.robot_pose()
    np.testing.assert_array_equal(pose, f.x[:3])
    np.testing.assert_array_equal(P_pose, f.P[:3, :3])
    mean, cov = f.landmark(2)
    np.testing.assert_array_equal(mean, f.x[7:9])
    np.testing.assert_array_equal(cov, f.P[7:9, 7:9])
    mean[0] = 1e9
    pose[0] = 1e9
    assert f.x[7] != 1e9 and f.x[0] != 1e9
    with pytest.raises(IndexError):
        f.landmark(3)


def test_constructor_rejects_bad_state_length():
    with pytest.raises(ValueError):
        TurtlebotEkfSlam(np.zeros(4), np.eye(4))
    with pytest.raises(ValueError):
        TurtlebotEkfSlam(np.zeros(2), np.eye(2))


# ---------------------------------------------------------------- simulation
def simulate(rng, steps, Q, R, P0, every=5, fov=math.radians(31), max_range=3.0,
             filt=None, truth=None, index=None):
    """One loop of the CIRS room: true motion, noisy increments, noisy sightings.

    Starts from ``filt``/``truth``/``index`` (landmark id -> filter index) to
    continue a run.  Returns the filter, the true final pose and the robot
    NEES at every step.
    """
    x0 = np.array([2.2, 1.4, math.pi / 2])
    if truth is None:
        truth = x0 + np.sqrt(np.diag(P0)) * rng.randn(3)
    f = filt if filt is not None else TurtlebotEkfSlam(x0, P0)
    index = {} if index is None else index
    Lq, Lr = np.linalg.cholesky(Q), np.linalg.cholesky(R)
    u_true = np.array([0.02, 0.0, 0.025])   # 0.2 m/s, 0.25 rad/s at 10 Hz: r = 0.8 m
    nees = []
    for k in range(steps):
        truth = true_motion(truth, u_true)
        assert f.prediction(0.0, u_true + Lq @ rng.randn(3), Q)
        if k % every == every - 1:
            ys, Rs, ss = [], [], []
            for i, lm in enumerate(CIRS_LANDMARKS):
                y = true_observation(truth, lm)
                if np.hypot(y[0], y[1]) > max_range or abs(math.atan2(y[1], y[0])) > fov:
                    continue
                y = y + Lr @ rng.randn(2)
                if i in index:
                    ys.append(y)
                    Rs.append(R)
                    ss.append(index[i])
                else:
                    index[i] = f.state_augmentation(y, R)
            if ys:
                f.update_batch(ys, Rs, ss)
        e = truth - f.x[:3]
        e[2] = wrap_angle(e[2])
        nees.append(e @ np.linalg.solve(f.P[:3, :3], e))
    return f, truth, np.array(nees)


def test_monte_carlo_robot_nees_inside_95_percent_band():
    """Average NEES of the robot pose over N runs vs chi2(3N)/N (95 %).

    Seeded (one loop of the room, 6 landmarks, 40 runs) and checked at four
    times along the loop.  For context: over 20 other seeds the average NEES
    of this set-up is about 3.2 (the well-known mild over-confidence of
    EKF-SLAM); a wrong Q, W or sign moves it far outside [2.29, 3.81].
    """
    N, steps = 40, 252
    Q = np.diag([0.004 ** 2, 0.002 ** 2, 0.003 ** 2])
    R = np.diag([0.02 ** 2, 0.02 ** 2])
    P0 = np.diag([0.01 ** 2] * 3)
    rng = np.random.RandomState(0)
    runs = []
    for _ in range(N):
        f, truth, nees = simulate(rng, steps, Q, R, P0)
        assert f.num_landmarks == 5  # landmark (0, 2.68) never enters the 62 deg view
        assert f.counts['accepted'] > 30
        runs.append(nees)
    mean = np.mean(runs, axis=0)
    lo = chi2_threshold(0.025, 3 * N) / N
    hi = chi2_threshold(0.975, 3 * N) / N
    assert lo == pytest.approx(2.289, abs=1e-3) and hi == pytest.approx(3.805, abs=1e-3)
    for k in (62, 125, 188, steps - 1):
        assert lo < mean[k] < hi, 'average NEES %.3f at step %d outside [%.3f, %.3f]' % (
            mean[k], k, lo, hi)


def test_long_run_covariance_stays_symmetric_psd():
    rng = np.random.RandomState(17)
    Q = np.diag([0.004 ** 2, 0.002 ** 2, 0.003 ** 2])
    R = np.diag([0.02 ** 2, 0.02 ** 2])
    P0 = np.diag([0.01 ** 2] * 3)
    f = TurtlebotEkfSlam(np.array([2.2, 1.4, math.pi / 2]), P0)
    truth, index = None, {}
    for _ in range(8):  # eight loops, 2016 steps
        f, truth, nees = simulate(rng, 252, Q, R, P0, every=2, filt=f, truth=truth,
                                  index=index, fov=math.pi)
        assert np.array_equal(f.P, f.P.T)
        eig = np.linalg.eigvalsh(f.P)
        assert eig.min() > -1e-12 * eig.max()
        assert np.all(np.isfinite(f.x))
    assert f.num_landmarks == 6
