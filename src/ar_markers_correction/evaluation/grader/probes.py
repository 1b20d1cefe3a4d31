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
