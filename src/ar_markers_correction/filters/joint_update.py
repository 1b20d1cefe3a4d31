"""One stacked EKF update with every sighting of a frame (``frame_update: joint``).

:meth:`.slam.TurtlebotEkfSlam.update_batch` applies a frame's ``m`` sightings one after the
other (``frame_update: sequential``, the default): each is linearised and gated at the state
the previous one left, ``m`` small steps of Python and numpy calls. With ``joint`` they are
linearised and gated at the state before the frame and applied in one update of the stacked
measurement:

.. math::
    H = \\begin{bmatrix} H_1 \\\\ \\vdots \\\\ H_m \\end{bmatrix}, \\quad
    S = H P H^T + \\operatorname{diag}(R_1, \\dots, R_m) = A A^T, \\quad
    V = A^{-1} H P

.. math::
    x \\leftarrow x + V^T A^{-1} z, \\qquad P \\leftarrow P - V^T V

(``K = P H^T S^{-1} = V^T A^{-1}``, ``K S K^T = V^T V``: the same update as the
textbook's, written with the Cholesky factor ``A`` so that the subtracted term is a
Gram matrix, symmetric positive semi-definite by construction.)

For a linear measurement the two give the same result (the sequential Kalman updates of
independent measurements equal the stacked one); for EKF-SLAM's they differ by the
relinearisation the sequential form does between sightings, second order in the
correction of one frame. The gate differs in the same way: each sighting is tested
(``d^2 = z_i^T S_ii^{-1} z_i``, its own 2 x 2 block) against the state before the frame,
where the sequential gate sees the state after the sightings before it. The cost is a few
calls on ``(2m, n)`` arrays instead of ~30 per sighting: at 50 landmarks in view
(n = 103) about 2 ms instead of 8–12 ms per frame (``bench/latency --frame-update``).
"""
import numpy as np

from .ekf import _all_finite


def stacked(blocks, n):
    """``(H (2m, n), z (2m,), R (2m, 2m))`` of the accepted sightings ``blocks``: each
    ``(H_c (2, 5), cols (5,), z (2,), R (2, 2))``, ``H_c`` the non-zero columns ``cols`` of
    its ``H``."""
    m = len(blocks)
    H = np.zeros((2 * m, n))
    z = np.empty(2 * m)
    R = np.zeros((2 * m, 2 * m))
    for k, (H_c, cols, z_k, R_k) in enumerate(blocks):
        rows = slice(2 * k, 2 * k + 2)
        H[rows, cols] = H_c
        z[rows] = z_k
        R[rows, rows] = R_k
    return H, z, R


def innovation_covariance(P, H, R):
    """``(P H^T, S = H P H^T + R symmetrized)``."""
    PHt = P.dot(H.T)
    S = H.dot(PHt) + R
    return PHt, 0.5 * (S + S.T)


def joint_correction(x, P, PHt, S, z):
    """``(x_new, P_new)`` of the stacked update (module docstring) with ``P H^T`` (n, 2m),
    ``S`` (2m, 2m) and the residual ``z`` (2m,), or None when ``S`` is not positive
    definite or a result is not finite. ``x``, ``P`` are not changed; the caller wraps the
    angles of ``x_new``."""
    try:
        A = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return None
    V = np.linalg.solve(A, PHt.T)              # A^-1 H P, (2m, n)
    x_new = x + V.T.dot(np.linalg.solve(A, z))
    P_new = P - V.T.dot(V)
    P_new = 0.5 * (P_new + P_new.T)
    if not _all_finite(x_new, P_new):
        return None
    return x_new, P_new


def stacked_model(robot, landmarks, robot_lin, landmarks_lin, offsets, n):
    """``(h (m, 2), H (2m, n))`` of ``m`` landmarks seen from ``robot`` ``(x, y, psi)``:
    ``h`` at ``robot`` and ``landmarks`` (m, 2), ``H`` (:mod:`.slam`'s five non-zero
    columns per sighting: the robot's and the landmark's at ``offsets``) at
    ``robot_lin`` ((3,) or one pose per landmark (m, 3)) and ``landmarks_lin`` (the
    First-Estimates Jacobians' linearisation points, or the same arrays)."""
    def rotated(pose, pts):                     # pose (3,) or one per landmark (m, 3)
        c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        d = pts - pose[..., :2]
        return c, s, d[:, 0], d[:, 1]
    c, s, dlx, dly = rotated(robot, landmarks)
    h = np.column_stack([c * dlx + s * dly, -s * dlx + c * dly])
    c, s, dlx, dly = rotated(robot_lin, landmarks_lin)
    m = len(offsets)
    H = np.zeros((2 * m, n))
    first, second = H[0::2], H[1::2]           # the rows of h_x and of h_y
    first[:, 0], first[:, 1], first[:, 2] = -c, -s, -s * dlx + c * dly
    second[:, 0], second[:, 1], second[:, 2] = s, -c, -c * dlx - s * dly
    k, j = np.arange(m), np.asarray(offsets)
    first[k, j], first[k, j + 1] = c, s
    second[k, j], second[k, j + 1] = -s, c
    return h, H


def block_gate(S, z):
    """Each sighting's own test on the stacked ``S`` (2m, 2m) and ``z`` (2m,): ``(d2 (m,),
    finite (m,), positive definite (m,))`` of its 2 x 2 block ``S_kk`` (``d2 = z_k^T
    S_kk^-1 z_k`` by the closed-form inverse; nan where the block is not usable)."""
    a, b, d = S[0::2, 0::2].diagonal(), S[0::2, 1::2].diagonal(), S[1::2, 1::2].diagonal()
    z0, z1 = z[0::2], z[1::2]
    finite = np.isfinite(a) & np.isfinite(b) & np.isfinite(d) & np.isfinite(z0) & \
        np.isfinite(z1)
    det = a * d - b * b
    pd = finite & (a > 0.0) & (det > 0.0) & np.isfinite(det)
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        d2 = np.where(pd, (d * z0 * z0 - 2.0 * b * z0 * z1 + a * z1 * z1) / np.where(
            pd, det, 1.0), np.nan)
    return d2, finite, pd
