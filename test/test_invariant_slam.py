"""Right-invariant EKF-SLAM (``filters/invariant_slam.py``, ``slam_filter: invariant``).

Oracles independent of the code under test: the group ``SE_{1+k}(2)`` as homogeneous
matrices with the matrix exponential and logarithm as power series (the Jacobians of the
group error by finite differences), a linear Kalman filter written here (the known-heading
special case, where the model is linear and Gaussian), the dense error-coordinate formulation
beside the structured one, the information along the unobservable directions, and the textbook
filter on a bundled simulated run.
"""
import math
import os

import numpy as np
import pytest

from ar_markers_correction.core.pipeline import DEFAULTS, EkfSlamPipeline
from ar_markers_correction.filters import TurtlebotEkfSlam
from ar_markers_correction.filters.invariant_slam import (
    InvariantEkfSlam, invariant_H, invariant_W, retract, retraction_jacobian, to_invariant)
from numdiff import numerical_jacobian

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# -- the group as matrices (the oracle) ---------------------------------------------------
def expm(A):
    """Matrix exponential: Taylor series with scaling and squaring."""
    s = max(0, int(math.ceil(math.log(max(np.abs(A).sum(axis=1).max(), 1e-300), 2)))) + 4
    B = A / 2.0 ** s
    out, term = np.eye(len(A)), np.eye(len(A))
    for k in range(1, 20):
        term = term.dot(B) / k
        out = out + term
    for _ in range(s):
        out = out.dot(out)
    return out


def logm(M):
    """Matrix logarithm near the identity: the series of log(I + A)."""
    A = M - np.eye(len(M))
    assert np.abs(A).max() < 0.1
    out, term = np.zeros_like(A), np.eye(len(M))
    for k in range(1, 30):
        term = term.dot(A)
        out = out + (-1) ** (k + 1) * term / k
    return out


def mat(x):
    """(3 + k) x (3 + k) matrix of the state [x, y, psi, l...]."""
    k = (len(x) - 3) // 2
    M = np.eye(3 + k)
    c, s = math.cos(x[2]), math.sin(x[2])
    M[:2, :2] = [[c, -s], [s, c]]
    M[:2, 2] = x[:2]
    for i in range(k):
        M[:2, 3 + i] = x[3 + 2 * i:5 + 2 * i]
    return M


def vec(M, psi_near=0.0):
    """State of a group matrix (the heading unwrapped near ``psi_near``)."""
    psi = math.atan2(M[1, 0], M[0, 0])
    psi += 2 * math.pi * round((psi_near - psi) / (2 * math.pi))
    return np.concatenate([M[:2, 2], [psi], M[:2, 3:].T.reshape(-1)])


def hat(xi):
    """Lie algebra matrix of xi = [v, theta, w...] (the filter's ordering)."""
    k = (len(xi) - 3) // 2
    A = np.zeros((3 + k, 3 + k))
    A[:2, :2] = [[0.0, -xi[2]], [xi[2], 0.0]]
    A[:2, 2] = xi[:2]
    for i in range(k):
        A[:2, 3 + i] = xi[3 + 2 * i:5 + 2 * i]
    return A


def vee(A):
    return np.concatenate([A[:2, 2], [A[1, 0]], A[:2, 3:].T.reshape(-1)])


def log_error(M_true, M_est):
    """xi with M_true = exp(xi) M_est."""
    return vee(logm(M_true.dot(np.linalg.inv(M_est))))


def h_of(x, s):
    c, sn = math.cos(x[2]), math.sin(x[2])
    d = x[3 + 2 * s:5 + 2 * s] - x[:2]
    return np.array([c * d[0] + sn * d[1], -sn * d[0] + c * d[1]])


def moved(x, u):
    """The motion model: X U(u)."""
    U = mat(np.asarray(u, dtype=float))[:3, :3]
    M = mat(x)
    M[:3, :3] = M[:3, :3].dot(U)
    return vec(M, x[2] + u[2])


STATE = np.array([0.7, -0.4, 2.9, 2.0, 1.5, -1.0, 3.0, 0.5, -2.5])


def random_filter(cls, seed=0, k=4, sigma=0.1):
    rng = np.random.RandomState(seed)
    f = cls(np.array([0.5, -0.2, 0.3]), np.diag([1e-2, 2e-2, 3e-2]))
    f.gate_probability = None
    for _ in range(k):
        f.state_augmentation(rng.randn(2) * 2.0, np.diag([1e-2, 2e-2]) * sigma)
    return f, rng


# -- Jacobians of the group error ---------------------------------------------------------
def test_retraction_is_the_group_exponential_and_T_its_jacobian():
    rng = np.random.RandomState(1)
    xi = rng.randn(len(STATE)) * 0.5
    np.testing.assert_allclose(retract(STATE, xi), vec(expm(hat(xi)).dot(mat(STATE)),
                                                       STATE[2] + xi[2]), atol=1e-12)
    num = numerical_jacobian(lambda e: vec(expm(hat(e)).dot(mat(STATE)), STATE[2]),
                             np.zeros(len(STATE)))
    np.testing.assert_allclose(retraction_jacobian(STATE), num, atol=1e-8)


def test_observation_jacobian_in_the_error_is_independent_of_position_and_map():
    for s in range(3):
        num = numerical_jacobian(lambda e: h_of(vec(expm(hat(e)).dot(mat(STATE))), s),
                                 np.zeros(len(STATE)))
        H_e = invariant_H(STATE, 3 + 2 * s)
        np.testing.assert_allclose(H_e, num, atol=1e-8)
        # the textbook H (usual coordinates) is H_e T^{-1}
        f = TurtlebotEkfSlam(STATE, np.eye(len(STATE)))
        np.testing.assert_allclose(f.calculate_H(s),
                                   H_e.dot(np.linalg.inv(retraction_jacobian(STATE))),
                                   atol=1e-12)
    moved_map = STATE.copy()
    moved_map[[0, 1, 3, 4, 5, 6]] += [3.0, -1.0, 0.5, 2.0, -4.0, 1.0]
    np.testing.assert_allclose(invariant_H(moved_map, 5), invariant_H(STATE, 5), atol=0)


def test_prediction_error_propagation_is_the_identity_and_the_noise_jacobian_W_e():
    u = np.array([0.3, 0.05, 0.4])
    after = moved(STATE, u)
    Phi = numerical_jacobian(
        lambda e: log_error(mat(moved(vec(expm(hat(e)).dot(mat(STATE))), u)), mat(after)),
        np.zeros(len(STATE)))
    np.testing.assert_allclose(Phi, np.eye(len(STATE)), atol=1e-7)
    W = numerical_jacobian(lambda n: log_error(mat(moved(STATE, u + n)), mat(after)),
                           np.zeros(3))
    np.testing.assert_allclose(invariant_W(STATE, after), W, atol=1e-7)


def test_augmentation_is_the_invariant_one():
    """The new landmark's error, by finite differences of the group error of the augmented
    state in (xi, sighting noise), gives P_e of the augmented state."""
    y = np.array([1.2, -0.7])
    rng = np.random.RandomState(4)
    A = rng.randn(len(STATE), len(STATE))
    P = A.dot(A.T) * 1e-2
    R = np.diag([1e-2, 4e-2])
    f = TurtlebotEkfSlam(STATE, P)
    f.state_augmentation(y, R)

    def augmented(x, yy):
        c, s = math.cos(x[2]), math.sin(x[2])
        return np.concatenate([x, x[:2] + [c * yy[0] - s * yy[1], s * yy[0] + c * yy[1]]])
    base = mat(augmented(STATE, y))

    def err(en):
        truth = vec(expm(hat(en[:len(STATE)])).dot(mat(STATE)), STATE[2])
        return log_error(mat(augmented(truth, y + en[len(STATE):])), base)
    G = numerical_jacobian(err, np.zeros(len(STATE) + 2))
    P_e = to_invariant(STATE, P)
    expected = G[:, :len(STATE)].dot(P_e).dot(G[:, :len(STATE)].T) + \
        G[:, len(STATE):].dot(R).dot(G[:, len(STATE):].T)
    np.testing.assert_allclose(to_invariant(f.x, f.P), expected, atol=1e-8)


# -- structured = dense, and the prediction is the textbook one ------------------------------
def test_structured_steps_equal_the_dense_error_coordinate_reference():
    a, rng = random_filter(InvariantEkfSlam, seed=2)
    b, _ = random_filter(InvariantEkfSlam, seed=2)
    t, _ = random_filter(TurtlebotEkfSlam, seed=2)
    Q = np.diag([1e-3, 2e-3, 3e-3])
    for step in range(6):
        u = np.array([0.3, 0.02, 0.3]) + 0.05 * rng.randn(3)
        a.prediction(0.0, u, Q)
        b.prediction_dense(0.0, u, Q)
        t.x, t.P = a.x.copy(), a.P.copy()
        np.testing.assert_allclose(a.x, b.x, atol=1e-12)
        np.testing.assert_allclose(a.P, b.P, atol=1e-12)
        ss = [0, 2, 3] if step % 2 else [1]
        ys = [h_of(a.x, s) + 0.2 * rng.randn(2) for s in ss]
        Rs = [np.diag([1e-2, 3e-2])] * len(ss)
        da = a.update_batch(ys, Rs, ss)
        db = [b.update_dense(y, R, s) for y, R, s in zip(ys, Rs, ss)]
        assert [d.mahalanobis_sq for d in da] == pytest.approx(
            [d.mahalanobis_sq for d in db], rel=1e-9)
        np.testing.assert_allclose(a.x, b.x, atol=1e-12)
        np.testing.assert_allclose(a.P, b.P, atol=1e-12)
        assert np.array_equal(a.P, a.P.T)
    # the invariant update is not the textbook one
    t.update_batch(ys, Rs, ss)
    assert np.abs(t.P - a.P).max() > 1e-6


def test_prediction_in_usual_coordinates_is_the_textbook_prediction():
    a, rng = random_filter(InvariantEkfSlam, seed=5)
    b, _ = random_filter(TurtlebotEkfSlam, seed=5)
    Q = np.diag([1e-3, 2e-3, 3e-3])
    b.x, b.P = a.x.copy(), a.P.copy()
    a.prediction_dense(0.0, [0.4, -0.1, 0.7], Q)     # the error-coordinate formulation
    b.prediction_dense(0.0, [0.4, -0.1, 0.7], Q)     # the textbook one
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)
    np.testing.assert_allclose(a.P, b.P, atol=1e-12)


# -- observability -------------------------------------------------------------------------
def null_space(x):
    """Global translation and rotation about the origin, in the usual coordinates."""
    N_e = np.zeros((len(x), 3))
    N_e[[0] + list(range(3, len(x), 2)), 0] = 1.0
    N_e[[1] + list(range(4, len(x), 2)), 1] = 1.0
    N_e[2, 2] = 1.0
    return retraction_jacobian(x).dot(N_e), N_e


def test_H_e_annihilates_translation_and_rotation_for_any_estimate():
    rng = np.random.RandomState(3)
    for _ in range(5):
        x = rng.randn(len(STATE)) * 3
        _, N_e = null_space(x)
        for j in (3, 5, 7):
            assert np.abs(invariant_H(x, j).dot(N_e)).max() < 1e-15


def information_along_null_space(f):
    N, _ = null_space(f.x)
    return N.T.dot(np.linalg.solve(f.P, N))


@pytest.mark.parametrize('cls, kept', [(InvariantEkfSlam, True), (TurtlebotEkfSlam, False)])
def test_updates_add_no_information_along_the_unobservable_directions(cls, kept):
    """N(x)^T P^{-1} N(x) (the information in the global translation and rotation at the
    current estimate) is unchanged by every update of the invariant filter; the textbook
    filter gains information in the rotation."""
    f, rng = random_filter(cls, seed=7, sigma=1.0)
    Q = np.diag([1e-3, 2e-3, 3e-3])
    gains = []
    for step in range(8):
        f.prediction(0.0, np.array([0.3, 0.02, 0.3]) + 0.05 * rng.randn(3), Q)
        before = information_along_null_space(f)
        ss = [0, 1, 2, 3]
        ys = [h_of(f.x, s) + 0.3 * rng.randn(2) for s in ss]
        f.update_batch(ys, [np.diag([1e-2, 3e-2])] * 4, ss)
        after = information_along_null_space(f)
        gains.append(np.abs(after - before).max() / np.abs(before).max())
    if kept:
        assert max(gains) < 1e-8, gains
    else:
        assert max(gains) > 1e-3, gains


# -- linear-Gaussian special case ------------------------------------------------------------
def test_known_heading_is_the_linear_kalman_filter():
    """With the heading known (zero variance, no heading noise) the model is linear in
    (position, landmarks): the filter must be the Kalman filter of that linear system."""
    rng = np.random.RandomState(11)
    k = 3
    x0 = np.concatenate([[0.2, 0.1, 0.0], rng.randn(2 * k) * 2])
    P0 = np.zeros((3 + 2 * k, 3 + 2 * k))
    P0[:2, :2] = np.diag([0.01, 0.02])
    B = rng.randn(2 * k, 2 * k) * 0.3
    P0[3:, 3:] = B.dot(B.T) + np.eye(2 * k) * 0.05
    f = InvariantEkfSlam(x0, P0)
    f.gate_probability = None
    lin = [0, 1] + list(range(3, 3 + 2 * k))      # the linear state [p, l]
    m, C = x0[lin].copy(), P0[np.ix_(lin, lin)].copy()
    psi = x0[2]
    for step in range(10):
        u = np.array([0.3, 0.1, 0.2 * rng.randn()])
        Q = np.diag([1e-3, 4e-3, 0.0])
        c, s = math.cos(psi), math.sin(psi)
        Rot = np.array([[c, -s], [s, c]])
        f.prediction(0.0, u, Q)
        m[:2] += Rot.dot(u[:2])
        C[:2, :2] += Rot.dot(Q[:2, :2]).dot(Rot.T)
        psi += u[2]
        c, s = math.cos(psi), math.sin(psi)
        Rt = np.array([[c, s], [-s, c]])
        for j in rng.permutation(k)[:2]:
            H = np.zeros((2, len(m)))
            H[:, :2], H[:, 2 + 2 * j:4 + 2 * j] = -Rt, Rt
            R = np.diag([0.02, 0.05])
            y = H.dot(m) + rng.randn(2) * 0.1
            f.update(y, R, int(j))
            K = C.dot(H.T).dot(np.linalg.inv(H.dot(C).dot(H.T) + R))
            m = m + K.dot(y - H.dot(m))
            C = (np.eye(len(m)) - K.dot(H)).dot(C)
            C = 0.5 * (C + C.T)
        np.testing.assert_allclose(f.x[lin], m, atol=1e-10)
        np.testing.assert_allclose(f.P[np.ix_(lin, lin)], C, atol=1e-10)
        assert abs(f.x[2] - math.atan2(math.sin(psi), math.cos(psi))) < 1e-12
        assert np.abs(f.P[2]).max() < 1e-15


# -- interface and pipeline ---------------------------------------------------------------
def test_options_select_the_filter_and_first_estimate_jacobians_stays_the_fej_alias():
    assert DEFAULTS['slam_filter'] in ('textbook', 'fej', 'invariant')
    p = EkfSlamPipeline({'slam_filter': 'invariant'})
    assert type(p.slam) is InvariantEkfSlam and p.slam.gate_probability == 0.99
    p = EkfSlamPipeline({'slam_filter': 'fej'})
    assert type(p.slam) is TurtlebotEkfSlam and p.slam.first_estimate_jacobians
    p = EkfSlamPipeline({'slam_filter': 'textbook'})
    assert type(p.slam) is TurtlebotEkfSlam and not p.slam.first_estimate_jacobians
    p = EkfSlamPipeline({'slam_filter': 'invariant', 'first_estimate_jacobians': True})
    assert type(p.slam) is TurtlebotEkfSlam and p.slam.first_estimate_jacobians
    with pytest.raises(ValueError):
        EkfSlamPipeline({'slam_filter': 'iekf'})
    with pytest.raises(ValueError):
        InvariantEkfSlam(np.zeros(3), np.eye(3)).first_estimate_jacobians = True


def test_set_pose_prior_map_and_rewind_work_with_the_invariant_filter():
    prior = {7: (np.array([2.0, 1.0]), np.eye(2) * 1e-2, 3)}
    p = EkfSlamPipeline({'slam_filter': 'invariant', 'initial_pose_from_odom': False})
    p.set_prior_map(prior)
    assert type(p.slam) is InvariantEkfSlam
    for i in range(11):
        p.on_odom(0.1 * i + 1.0, [0.2, 0.0, 0.1])
    p.on_markers(2.0, [(7, [1.6, 0.9], np.eye(2) * 1e-3)])
    assert p.counters()['updates'] == 1
    p.set_pose([1.0, 2.0, 0.5], np.diag([0.04, 0.04, 0.01]))
    pose, cov = p.pose()
    np.testing.assert_allclose(pose, [1.0, 2.0, 0.5], atol=1e-9)
    np.testing.assert_allclose(cov, np.diag([0.04, 0.04, 0.01]), atol=1e-5)
    assert np.abs(p.slam.get_P()[:3, 3:]).max() == 0.0
    assert list(p.map_entries()) == [7]


def test_pipeline_on_a_bundled_run_is_as_accurate_as_the_textbook_and_consistent():
    from ar_markers_correction.core.pipeline_runner import run_simulation
    from ar_markers_correction.datasets import bundled
    from ar_markers_correction.sim import simulator
    from ar_markers_correction.sim.world import load_world
    from ar_markers_correction.filters.angles import wrap_angle
    w = load_world(os.path.join(ROOT, 'config', 'worlds', 'gazebo_sim.yaml'))
    sim = simulator.simulate(w, seed=101, laps=1)
    out = {}
    for name in ('textbook', 'invariant'):
        params = dict(bundled.ekf_sim_params(), slam_filter=name)
        r = run_simulation(sim, seed=201, correction=True, accepted_ids=w.accepted_ids,
                           calibration_file=bundled.path('config/calibration_gazebo.yaml'),
                           ekf_params=params)
        e = r['pose'] - r['truth']
        e[:, 2] = wrap_angle(e[:, 2])
        nees = np.einsum('ki,kij,kj->k', e, np.linalg.inv(r['cov']), e)
        out[name] = (float(np.sqrt(np.mean(np.sum(e[:, :2] ** 2, axis=1)))),
                     float(np.mean(nees)), len(r['landmarks']))
    ate_t, _, n_t = out['textbook']
    ate_i, nees_i, n_i = out['invariant']
    assert n_i == n_t == len(sim.marker_ids)
    assert ate_i < 0.10 and ate_i <= 1.1 * ate_t, out
    assert 0.5 < nees_i < 9.0, out
