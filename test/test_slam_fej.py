"""First-Estimates Jacobian option of TurtlebotEkfSlam (``first_estimate_jacobians``).

Checked against independent closed forms: the prediction's covariance with ``A_r``'s third
column the displacement between consecutive predicted poses, the update (Kalman gain, Joseph
form) with ``H`` built by hand at the predicted robot pose and the landmark's first
estimate, and the FEJ property itself: the linearised prediction and measurement models
leave the global translation and rotation of (robot, landmark) unobservable, which the
textbook EKF's linearisation (at the updated estimates) does not.
"""
import math

import numpy as np

from ar_markers_correction.core.pipeline import DEFAULTS, EkfSlamPipeline
from ar_markers_correction.filters import TurtlebotEkfSlam


def rot(a):
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def H_at(robot, lm):
    """2 x 5 Jacobian of h = Rot(ψ)ᵀ (l - p) w.r.t. [x, y, ψ, lx, ly], by hand."""
    c, s = math.cos(robot[2]), math.sin(robot[2])
    dx, dy = lm[0] - robot[0], lm[1] - robot[1]
    return np.array([[-c, -s, -s * dx + c * dy, c, s],
                     [s, -c, -c * dx - s * dy, -s, c]])


def filt(fej, seed=0):
    rng = np.random.RandomState(seed)
    x0 = np.array([0.5, -0.2, 0.3])
    f = TurtlebotEkfSlam(x0, np.diag([1e-4, 1e-4, 1e-5]))
    f.first_estimate_jacobians = fej
    f.gate_probability = None
    f.state_augmentation([2.0, 0.5], np.eye(2) * 1e-3)
    return f, rng


def test_default_is_the_textbook_filter_and_the_pipeline_passes_the_option():
    assert DEFAULTS['first_estimate_jacobians'] is False
    assert TurtlebotEkfSlam(np.zeros(3), np.eye(3)).first_estimate_jacobians is False
    assert EkfSlamPipeline({'first_estimate_jacobians': True}).slam.first_estimate_jacobians
    # off: the same numbers as before the option existed (the dense reference)
    a, _ = filt(False)
    b, _ = filt(False)
    Q = np.diag([1e-4, 2e-4, 3e-5])
    a.prediction(0.0, [0.3, 0.02, 0.1], Q)
    b.prediction_dense(0.0, [0.3, 0.02, 0.1], Q)
    a.update([1.6, 0.2], np.eye(2) * 1e-3, 0)
    b.update_dense([1.6, 0.2], np.eye(2) * 1e-3, 0)
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)
    np.testing.assert_allclose(a.P, b.P, atol=1e-12)


def test_fej_prediction_and_update_against_closed_forms():
    f, rng = filt(True)
    first_lm = f.x[3:5].copy()
    Q = np.diag([1e-4, 2e-4, 3e-5])
    prior = f.x[:3].copy()          # the initial pose counts as the first "predicted" pose
    for step in range(4):
        u = np.array([0.3, 0.02, 0.15]) + 0.01 * rng.randn(3)
        x_before, P_before = f.x.copy(), f.P.copy()
        f.prediction(0.0, u, Q)
        pred = f.x[:3].copy()
        # closed form: A_r's third column is the displacement between predicted poses
        c, s = math.cos(x_before[2]), math.sin(x_before[2])
        np.testing.assert_allclose(pred[:2], x_before[:2] + rot(x_before[2]).dot(u[:2]),
                                   atol=1e-12)
        A = np.eye(5)
        A[0, 2] = -(pred[1] - prior[1])
        A[1, 2] = pred[0] - prior[0]
        W = np.zeros((5, 3))
        W[:2, :2] = [[c, -s], [s, c]]
        W[2, 2] = 1.0
        np.testing.assert_allclose(f.P, A.dot(P_before).dot(A.T) + W.dot(Q).dot(W.T),
                                   atol=1e-14)
        prior = pred
        # update: H at the predicted pose and the landmark's first estimate
        y = np.array([1.5, 0.3]) + 0.05 * rng.randn(2)
        R = np.diag([1e-3, 2e-3])
        x_p, P_p = f.x.copy(), f.P.copy()
        f.update(y, R, 0)
        H = H_at(pred, first_lm)
        Z = H.dot(P_p).dot(H.T) + R
        K = P_p.dot(H.T).dot(np.linalg.inv(Z))
        c, s = math.cos(x_p[2]), math.sin(x_p[2])
        d = x_p[3:5] - x_p[:2]
        h = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])   # residual at the estimate
        I_KH = np.eye(5) - K.dot(H)
        np.testing.assert_allclose(f.x, x_p + K.dot(y - h), atol=1e-12)
        np.testing.assert_allclose(f.P, I_KH.dot(P_p).dot(I_KH.T) + K.dot(R).dot(K.T),
                                   atol=1e-14)
        np.testing.assert_allclose(f.x[:3] - pred, (K.dot(y - h))[:3], atol=1e-12)
    # the textbook filter linearises at the updated estimate: different numbers
    g, _ = filt(False)
    rng = np.random.RandomState(0)
    for step in range(4):
        u = np.array([0.3, 0.02, 0.15]) + 0.01 * rng.randn(3)
        g.prediction(0.0, u, Q)
        g.update(np.array([1.5, 0.3]) + 0.05 * rng.randn(2), np.diag([1e-3, 2e-3]), 0)
    assert np.abs(g.P - f.P).max() > 1e-8


def test_fej_keeps_the_unobservable_directions_unobservable():
    """The global translation and rotation of (robot, landmark) must lie in the null space
    of the observability matrix [H_1; H_2 Φ_1; H_3 Φ_2 Φ_1; ...] of the linearised system.
    With FEJ they do, to rounding; with the textbook Jacobians the rotation does not (the
    EKF-SLAM inconsistency)."""
    def observability(fej):
        f, rng = filt(fej, seed=3)
        Q = np.diag([1e-4, 2e-4, 3e-5])
        prior = f.x[:3].copy()
        first = f.x[3:5].copy()
        Phi = np.eye(5)
        rows = []
        for step in range(6):
            u = np.array([0.3, 0.02, 0.15]) + 0.01 * rng.randn(3)
            x_before = f.x.copy()
            f.prediction(0.0, u, Q)
            pred = f.x[:3].copy()
            A = np.eye(5)
            if fej:
                A[0, 2], A[1, 2] = -(pred[1] - prior[1]), pred[0] - prior[0]
            else:
                d = rot(x_before[2]).dot(u[:2])
                A[0, 2], A[1, 2] = -d[1], d[0]
            Phi = A.dot(Phi)
            H = H_at(pred, first) if fej else H_at(pred, f.x[3:5])
            rows.append(H.dot(Phi))
            y = np.array([1.5, 0.3]) + 0.05 * rng.randn(2)
            f.update(y, np.diag([1e-3, 2e-3]), 0)
            prior = pred
        return np.vstack(rows), f
    # the unobservable directions at the initial linearisation point
    x0 = np.array([0.5, -0.2, 0.3])
    M_fej, f = observability(True)
    l0 = f._first[3]
    N = np.zeros((5, 3))
    N[0, 0] = N[1, 1] = N[3, 0] = N[4, 1] = 1.0          # translation
    N[:, 2] = [-x0[1], x0[0], 1.0, -l0[1], l0[0]]         # rotation about the origin
    assert np.abs(M_fej.dot(N)).max() < 1e-12
    M_std, g = observability(False)
    N[:, 2] = [-x0[1], x0[0], 1.0, -g._first[3][1], g._first[3][0]]
    assert np.abs(M_std.dot(N[:, :2])).max() < 1e-12       # translation: fine for both
    assert np.abs(M_std.dot(N[:, 2])).max() > 1e-4         # rotation: gains information
