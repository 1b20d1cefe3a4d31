"""The checks' seeded random inputs, and the grader's own test model of the generic filter."""
import copy
import math

import numpy as np


def spd(rng, n, scale=0.05):
    """A random symmetric positive definite (n, n) matrix of magnitude about ``scale``."""
    a = rng.randn(n, n)
    return scale * (a.dot(a.T) / n + 0.2 * np.eye(n))


def slam_state(rng, k=3):
    """A random SLAM state (a pose in the arena and ``k`` landmarks) and its covariance."""
    pose = [rng.uniform(0.2, 2.8), rng.uniform(0.2, 2.8), rng.uniform(-3.0, 3.0)]
    lm = rng.uniform(0.0, 3.0, 2 * k)
    return np.concatenate([pose, lm]), spd(rng, 3 + 2 * k, 0.02)


def innovation(rng, Z, d2):
    """An innovation ``z`` with ``z^T Z^-1 z = d2``."""
    e = rng.randn(Z.shape[0])
    e /= np.linalg.norm(e)
    return math.sqrt(d2) * np.linalg.cholesky(Z).dot(e)


# The grader's own model for the generic filter: a unicycle (x, y, yaw), u = [v, w], two
# noise inputs, and a non-linear 2-D measurement.
def _probe_f(self, inc_t=0.0, u=None):
    x = self.x
    return np.array([x[0] + inc_t * u[0] * math.cos(x[2]), x[1] + inc_t * u[0] * math.sin(x[2]),
                     x[2] + inc_t * u[1]])


def _probe_A(self, inc_t=0.0, u=None):
    x = self.x
    return np.array([[1.0, 0.0, -inc_t * u[0] * math.sin(x[2])],
                     [0.0, 1.0, inc_t * u[0] * math.cos(x[2])],
                     [0.0, 0.0, 1.0]])


def _probe_W(self, inc_t=0.0, u=None):
    c, s = math.cos(self.x[2]), math.sin(self.x[2])
    return np.array([[inc_t * c, 0.0], [inc_t * s, 0.0], [0.0, inc_t]])


def probe_h(self, s=None):
    x = self.x
    return np.array([0.5 * x[0] ** 2 + x[1], x[1] * math.cos(x[2])])


def _probe_H(self, s=None):
    x = self.x
    return np.array([[x[0], 1.0, 0.0], [0.0, math.cos(x[2]), -x[1] * math.sin(x[2])]])


_PROBE_HOOKS = {'calculate_f': _probe_f, 'calculate_A': _probe_A, 'calculate_B': _probe_W,
                'calculate_W': _probe_W, 'calculate_h': probe_h, 'calculate_H': _probe_H}


def probe_class(base):
    return type('GraderTestModel', (base,), dict(_PROBE_HOOKS))


def jacobians_after_f_hint(student_P, ref_copy, inc_t, u, Q):
    """The hint when the student's P is what A and W evaluated AFTER x = f(x, u) give."""
    try:
        r = copy.deepcopy(ref_copy)
        P = r.P.copy()
        r.x = np.asarray(r.calculate_f(inc_t, u), dtype=float)
        A = np.asarray(r.calculate_A(inc_t, u))
        W = np.asarray(r.calculate_W(inc_t, u))
        alt = A.dot(P).dot(A.T) + W.dot(Q).dot(W.T)
        if np.allclose(np.asarray(student_P, dtype=float), alt, rtol=1e-6, atol=1e-12):
            return ('; that is P with A and W taken after x = f(x, u): compute A and W '
                    'first, at the state the motion starts from')
    except Exception:  # noqa: B902 - only a hint
        pass
    return ''


def joseph_hint(student_P, ref_copy, R, s=None):
    """The hint when the student's updated P is the Joseph form without its ``K R K^T`` term
    (``(I - K H) P (I - K H)^T``), from the reference's state before the update."""
    try:
        r = copy.deepcopy(ref_copy)
        P = np.asarray(r.P, dtype=float)
        H = np.asarray(r.calculate_H() if s is None else r.calculate_H(s), dtype=float)
        K = P.dot(H.T).dot(np.linalg.inv(H.dot(P).dot(H.T) + R))
        IKH = np.eye(len(P)) - K.dot(H)
        g = np.asarray(student_P, dtype=float)
        for alt in (IKH.dot(P).dot(IKH.T), IKH.dot(P).dot(IKH.T).T):
            if np.allclose(g, alt, rtol=1e-6, atol=1e-12):
                return ('; that is the Joseph form without its last term: P = (I - K H) P '
                        '(I - K H)^T + K R K^T (the K R K^T term is missing)')
    except Exception:  # noqa: B902 - only a hint
        pass
    return ''


def landmark_column_hint(got, expected):
    """For a wrong H of TurtlebotEkfSlam: which landmark the first wrong column belongs to,
    and where the student's landmark columns are when they are at another landmark's."""
    try:
        g, e = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
        bad = np.argwhere(~np.isclose(g, e, rtol=1e-6, atol=1e-9))
        col = int(bad[0][1])
        if col < 3:
            return '; column %d is the robot pose (x, y, psi)' % col
        text = '; column %d is landmark %d\'s %s (state index 3 + 2 s)' % (
            col, (col - 3) // 2, 'xy'[(col - 3) % 2])
        cols = [c for c in range(3, g.shape[1]) if np.any(g[:, c] != 0.0)]
        want = [c for c in range(3, e.shape[1]) if np.any(e[:, c] != 0.0)]
        if cols and cols != want:
            text += ('; your landmark columns are %s (landmark %s), expected %s (landmark %s)'
                     % (cols, sorted(set((c - 3) // 2 for c in cols)), want,
                        sorted(set((c - 3) // 2 for c in want))))
        return text
    except Exception:  # noqa: B902 - only a hint
        return ''
