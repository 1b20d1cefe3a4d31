"""Where is the robot on a known map? A closed-form fix from a few frames of sightings.

A *window* is the last frames (each: the odometry increment from the previous window frame, the
sightings of mapped landmarks). Every sighting is moved into the newest frame through the
increments, ``z = Rot(θ_C)ᵀ (y − t_C)`` with ``C = (t_C, θ_C)`` the newest frame's pose in the
sighting's frame, and the newest frame's pose ``T = (t, θ)`` in the map solves the weighted
least squares ``m_a ≈ t + Rot(θ) z_a`` over the sightings ``a``: a 2-D Procrustes alignment
(closed form) refined by Gauss-Newton with the full noise covariance — the map's joint
covariance of the landmarks seen (the same landmark seen twice shares its map error), each
sighting's R, and the increments' covariances (correlated through the increments they share).

The fix needs sightings of **at least two distinct landmarks** in the window: with point
landmarks, one landmark seen in any number of frames fixes the robot's distance and bearing
to it but not the rotation about it (``t + Rot(θ) z = m`` holds for a whole circle of poses,
and a second frame of the same landmark moved through the odometry gives the same ``z``
again), so "one landmark in two frames with odometry between" cannot give a pose; two
landmarks seen one at a time, with the odometry between, can. A fix is accepted only when its
residual passes the χ² test (2K − 3 dof) and its σ are below ``relocalization_max_sigma``.

Its covariance ``P = (Jᵀ Σ⁻¹ J)⁻¹`` and its cross-covariance with the map
``P_rL = P Jᵀ Σ⁻¹ · C[sightings, :]`` (the pose is a linear function of the landmarks it used)
start the Schmidt filter (:mod:`schmidt`).
"""
import collections
import math

import numpy as np

from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.filters.gating import chi2_threshold
from ar_markers_correction.core.transforms import se2_compose, se2_compose_jacobians

#: One frame of a window: ``stamp``, ``inc`` (3,) and ``inc_cov`` (3, 3) the odometry since the
#: previous window frame, ``sightings`` [(id, y (2,), R (2, 2))] of mapped landmarks.
WindowFrame = collections.namedtuple('WindowFrame', ['stamp', 'inc', 'inc_cov', 'sightings'])

#: An accepted fix: the newest frame's ``pose`` (3,), ``cov`` (3, 3), ``cross`` (3, 2n) with the
#: map, ``chi2`` and ``dof`` of the residual, ``ids`` the landmarks used, ``pairs`` sightings.
MapFix = collections.namedtuple('MapFix', ['stamp', 'pose', 'cov', 'cross', 'chi2', 'dof',
                                           'ids', 'pairs'])


def _rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _drot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[-s, -c], [c, -s]])


def relative_poses(frames):
    """``(C, D)``: ``C[i]`` the newest frame's pose in frame ``i`` (3,) and ``D[i]`` its
    Jacobian (3, 3(m − 1)) with respect to the stacked increments of frames 1 … m − 1."""
    m = len(frames)
    C = [None] * m
    D = [None] * m
    C[-1] = np.zeros(3)
    D[-1] = np.zeros((3, 3 * (m - 1)))
    for i in range(m - 2, -1, -1):
        inc = np.asarray(frames[i + 1].inc, dtype=float)
        ja, jb = se2_compose_jacobians(inc, C[i + 1])
        C[i] = se2_compose(inc, C[i + 1])
        D[i] = jb.dot(D[i + 1])
        D[i][:, 3 * i:3 * i + 3] += ja
    return C, D


def _pairs(frames, cmap, max_pairs, per_landmark):
    """The sightings of mapped landmarks, newest first, at most ``max_pairs`` and at most
    ``per_landmark`` of each landmark: ``[(frame index, id, y, R)]``."""
    out = []
    count = {}
    for i in range(len(frames) - 1, -1, -1):
        for mid, y, R in frames[i].sightings:
            mid = int(mid)
            if mid in cmap and len(out) < max_pairs and count.get(mid, 0) < per_landmark:
                count[mid] = count.get(mid, 0) + 1
                out.append((i, mid, np.asarray(y, dtype=float), np.asarray(R, dtype=float)))
    return out


def _in_newest(frames, pairs):
    """``(z (K, 2), Σ_z (2K, 2K))``: the sightings in the newest frame and their covariance."""
    C, D = relative_poses(frames)
    m = len(frames)
    Q = np.zeros((3 * (m - 1), 3 * (m - 1)))
    for k in range(1, m):
        Q[3 * (k - 1):3 * k, 3 * (k - 1):3 * k] = frames[k].inc_cov
    K = len(pairs)
    z = np.zeros((K, 2))
    J_inc = np.zeros((2 * K, 3 * (m - 1)))
    S = np.zeros((2 * K, 2 * K))
    for a, (i, _, y, R) in enumerate(pairs):
        c = C[i]
        rt = _rot(c[2]).T
        d = y - c[:2]
        z[a] = rt.dot(d)
        j_c = np.hstack([-rt, _drot(c[2]).T.dot(d).reshape(2, 1)])
        J_inc[2 * a:2 * a + 2] = j_c.dot(D[i])
        S[2 * a:2 * a + 2, 2 * a:2 * a + 2] = rt.dot(R).dot(rt.T)
    return z, S + J_inc.dot(Q).dot(J_inc.T)


def procrustes(z, m):
    """The rigid ``(t, θ)`` minimising ``Σ |m_a − t − Rot(θ) z_a|²`` (closed form)."""
    zc, mc = z.mean(axis=0), m.mean(axis=0)
    dz, dm = z - zc, m - mc
    theta = math.atan2(np.sum(dz[:, 0] * dm[:, 1] - dz[:, 1] * dm[:, 0]),
                       np.sum(dz[:, 0] * dm[:, 0] + dz[:, 1] * dm[:, 1]))
    return np.concatenate([mc - _rot(theta).dot(zc), [theta]])


def solve(z, Sz, m, Cm, iterations=5):
    """Gauss-Newton from :func:`procrustes` on ``m_a = t + Rot(θ) z_a + noise``, the noise of
    covariance ``Cm + Rot Σ_z Rotᵀ``. Returns ``(pose, P, A, chi2)`` with ``A = P Jᵀ Σ⁻¹``,
    the pose's derivative with respect to the stacked landmark means."""
    K = len(z)
    T = procrustes(z, m)
    for it in range(iterations + 1):
        rot, drot = _rot(T[2]), _drot(T[2])
        Rb = np.kron(np.eye(K), rot)
        W = np.linalg.inv(Cm + Rb.dot(Sz).dot(Rb.T))
        r = (m - (T[:2] + z.dot(rot.T))).reshape(-1)
        J = np.zeros((2 * K, 3))
        J[0::2, 0] = 1.0
        J[1::2, 1] = 1.0
        J[:, 2] = z.dot(drot.T).reshape(-1)
        P = np.linalg.inv(J.T.dot(W).dot(J))
        step = P.dot(J.T.dot(W).dot(r))
        if it == iterations:
            break
        T = T + step
        T[2] = wrap_angle(T[2])
    return T, 0.5 * (P + P.T), P.dot(J.T).dot(W), float(r.dot(W).dot(r))


class MapFixer(object):
    """Fixes of the robot pose from windows of frames on a map (module docstring).

    Parameters
    ----------
    gate_probability : float
        Of the residual's χ² test.
    max_sigma : (float, float)
        m, rad: a fix less certain than this is not taken (wait for more sightings).
    max_pairs : int
        Sightings used at most (the newest), bounding the cost.
    per_landmark : int
        Sightings of one landmark used at most (the newest): consecutive frames see a
        landmark from nearly the same place with nearly the same detector error, so taking
        dozens of them as independent would make the fix overconfident.
    """

    def __init__(self, gate_probability=0.99, max_sigma=(0.3, 0.2), max_pairs=40,
                 per_landmark=3):
        self.p = float(gate_probability)
        self.max_sigma = (float(max_sigma[0]), float(max_sigma[1]))
        self.max_pairs = int(max_pairs)
        self.per_landmark = int(per_landmark)

    def fix(self, frames, cmap):
        """``(MapFix, '')`` or ``(None, reason)`` for the window ``frames`` (oldest first)."""
        frames = list(frames)
        pairs = _pairs(frames, cmap, self.max_pairs, self.per_landmark)
        ids = sorted(set(mid for _, mid, _, _ in pairs))
        if len(ids) < 2:
            return None, ('no known landmark in view' if not ids else
                          'one known landmark in view (id %d): the rotation about it is '
                          'unknown until a second one is seen' % ids[0])
        z, Sz = _in_newest(frames, pairs)
        cols = np.concatenate([np.arange(2 * cmap.index[mid], 2 * cmap.index[mid] + 2)
                               for _, mid, _, _ in pairs])
        m = np.array([cmap.mean(mid) for _, mid, _, _ in pairs])
        try:
            pose, P, A, chi2 = solve(z, Sz, m, cmap.C[np.ix_(cols, cols)])
        except np.linalg.LinAlgError:
            return None, 'degenerate geometry of the landmarks in view'
        dof = 2 * len(pairs) - 3
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(P))):
            return None, 'degenerate geometry of the landmarks in view'
        if chi2 > chi2_threshold(self.p, dof):
            return None, ('the sightings disagree with the map (chi2 %.1f, %d dof)'
                          % (chi2, dof))
        sx, sth = math.sqrt(max(P[0, 0], P[1, 1])), math.sqrt(P[2, 2])
        if sx > self.max_sigma[0] or sth > self.max_sigma[1]:
            return None, ('landmarks too close together to fix the pose (sigma %.2f m, '
                          '%.2f rad)' % (sx, sth))
        return MapFix(frames[-1].stamp, pose, P, A.dot(cmap.C[cols]), chi2, dof, ids,
                      len(pairs)), ''

    def fix_shrinking(self, frames, cmap):
        """:meth:`fix` of the whole window, else of its newer half, …, else of the newest frame
        (a window that spans a kidnap, or an old outlier, disagrees with itself)."""
        frames = list(frames)
        fix, reason = self.fix(frames, cmap)
        while fix is None and len(frames) > 1 and 'disagree' in reason:
            frames = frames[len(frames) // 2:]
            fix, reason = self.fix(frames, cmap)
        return fix, reason
