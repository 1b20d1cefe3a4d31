"""Localization on a saved map: a Schmidt (consider) EKF of the robot pose alone.

The state is the robot pose ``r = [x, y, ψ]``; the landmarks ``L`` (2n) of the map are *consider*
parameters: their means and their joint covariance ``C`` (what SLAM left in the map file) are
fixed, never re-estimated, but their uncertainty is carried as the cross-covariance ``P_rL``
(3 × 2n) so that the robot's covariance says how well it knows where it is *in the true
room*, not only relative to the map's numbers. A filter that treats the map as exact (or adds
``C`` to each sighting's R as if every sighting drew a new map error) grows overconfident as the
same landmark is seen again and again; the Schmidt update is the optimal filter of ``r`` given
that ``L`` is not to be updated (Schmidt 1966; Simon, *Optimal State Estimation*, §7.5).

One sighting ``y`` of landmark ``l`` (columns ``J`` of the map), ``h = Rot(ψ)ᵀ (l − p)``::

    U   = P_rr H_rᵀ + P_rJ H_lᵀ                                   (3, 2)
    S   = H_r U + H_l (P_rJᵀ H_rᵀ + C_JJ H_lᵀ) + R                (2, 2)
    K   = U S⁻¹                  (the landmark gain is 0: that is the Schmidt filter)
    r  += K (y − h)
    P_rr −= U S⁻¹ Uᵀ
    P_rL −= K (H_r P_rL + H_l C_J·)

A prediction by the odometry increment ``u`` (covariance ``Q``): ``r ← r ⊕ u``,
``P_rr ← A P_rr Aᵀ + W Q Wᵀ``, ``P_rL ← A P_rL``. The joint ``[[P_rr, P_rL], [P_Lr, C]]``
stays the covariance of ``(r, L)``, positive semi-definite. Cost per sighting: the 3 × 2n row of
``P_rL`` (O(n) multiply-adds; no n × n work at all: ``bench/localization`` measures it against
the map size).
"""
import math

import numpy as np

from ar_markers_correction.core.transforms import se2_compose_jacobians
from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.filters.ekf import ACCEPTED, GATED
from ar_markers_correction.filters.gating import GateDecision, chi2_threshold

NON_FINITE = 'non_finite'


def observation(pose, landmark):
    """``h = Rot(ψ)ᵀ (l − p)``, the landmark in the robot frame, and its Jacobians
    ``H_r`` (2, 3) and ``H_l`` (2, 2)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = landmark[0] - pose[0], landmark[1] - pose[1]
    h = np.array([c * dx + s * dy, -s * dx + c * dy])
    H_r = np.array([[-c, -s, -s * dx + c * dy],
                    [s, -c, -c * dx - s * dy]])
    H_l = np.array([[c, s], [-s, c]])
    return h, H_r, H_l


def motion_jacobians(pose, u):
    """``A = ∂(r ⊕ u)/∂r`` and ``W = ∂(r ⊕ u)/∂u`` (3, 3)."""
    return se2_compose_jacobians(pose, u)


class ConsideredMap(object):
    """The saved map as consider parameters: ids, means (2n,), joint covariance C (2n, 2n).

    Parameters
    ----------
    ids : sequence of int
    means : array_like (n, 2)
    joint : array_like (2n, 2n)
        The landmarks' joint covariance (block diagonal when the file had no joint one).
    """

    def __init__(self, ids, means, joint):
        self.ids = [int(i) for i in ids]
        self.index = dict((mid, k) for k, mid in enumerate(self.ids))
        self.means = np.asarray(means, dtype=float).reshape(len(self.ids), 2)
        self.C = np.asarray(joint, dtype=float).reshape(2 * len(self.ids), 2 * len(self.ids))

    def __len__(self):
        return len(self.ids)

    def __contains__(self, mid):
        return mid in self.index

    def columns(self, mid):
        """Columns ``[2k, 2k + 2)`` of landmark ``mid`` in C and P_rL."""
        k = self.index[mid]
        return slice(2 * k, 2 * k + 2)

    def mean(self, mid):
        return self.means[self.index[mid]]

    def marginal(self, mid):
        J = self.columns(mid)
        return self.C[J, J].copy()

    def add(self, mid, mean, cov, cross):
        """Append landmark ``mid`` with its covariance (2, 2) and its cross-covariance with the
        others (2, 2n)."""
        n2 = self.C.shape[0]
        C = np.zeros((n2 + 2, n2 + 2))
        C[:n2, :n2] = self.C
        C[n2:, :n2] = cross
        C[:n2, n2:] = np.asarray(cross).T
        C[n2:, n2:] = 0.5 * (cov + np.asarray(cov).T)
        self.C = C
        self.index[int(mid)] = len(self.ids)
        self.ids.append(int(mid))
        self.means = np.vstack([self.means, np.asarray(mean, dtype=float).reshape(1, 2)])


class SchmidtLocalizer(object):
    """The robot pose on a :class:`ConsideredMap` (see the module docstring).

    Parameters
    ----------
    cmap : ConsideredMap
    pose : array_like (3,)
    P : array_like (3, 3)
    P_rL : array_like (3, 2n), optional
        Cross-covariance with the map (0: a pose known independently of the map, e.g. typed
        in by the user; a pose computed from the map is correlated with it).
    gate_probability : float
    """

    def __init__(self, cmap, pose, P, P_rL=None, gate_probability=0.99):
        self.map = cmap
        self.x = np.asarray(pose, dtype=float).reshape(3).copy()
        self.x[2] = wrap_angle(self.x[2])
        self.P = 0.5 * (np.asarray(P, dtype=float) + np.asarray(P, dtype=float).T)
        self.P_rL = (np.zeros((3, 2 * len(cmap))) if P_rL is None
                     else np.asarray(P_rL, dtype=float).reshape(3, 2 * len(cmap)).copy())
        self.threshold = chi2_threshold(gate_probability, 2)

    def robot_pose(self):
        """``(pose (3,), covariance (3, 3))``, copies."""
        return self.x.copy(), self.P.copy()

    def prediction(self, u, Q):
        """Move by the increment ``u`` (3,) of covariance ``Q`` (3, 3)."""
        u = np.asarray(u, dtype=float)
        A, W = motion_jacobians(self.x, u)
        c, s = math.cos(self.x[2]), math.sin(self.x[2])
        self.x = np.array([self.x[0] + c * u[0] - s * u[1], self.x[1] + s * u[0] + c * u[1],
                           wrap_angle(self.x[2] + u[2])])
        P = A.dot(self.P).dot(A.T) + W.dot(np.asarray(Q, dtype=float)).dot(W.T)
        self.P = 0.5 * (P + P.T)
        self.P_rL = A.dot(self.P_rL)

    def innovation(self, y, R, mid):
        """``(ν, S, U, H_r, H_l)`` of a sighting ``y`` of landmark ``mid`` (not applied)."""
        J = self.map.columns(mid)
        h, H_r, H_l = observation(self.x, self.map.mean(mid))
        P_rJ = self.P_rL[:, J]
        U = self.P.dot(H_r.T) + P_rJ.dot(H_l.T)
        S = H_r.dot(U) + H_l.dot(P_rJ.T.dot(H_r.T) + self.map.C[J, J].dot(H_l.T)) + R
        return np.asarray(y, dtype=float) - h, 0.5 * (S + S.T), U, H_r, H_l

    def update(self, y, R, mid):
        """One gated Schmidt update; returns its :class:`GateDecision`."""
        nu, S, U, H_r, H_l = self.innovation(y, R, mid)
        try:
            Sinv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            return GateDecision(False, float('nan'), self.threshold, 2, NON_FINITE)
        d2 = float(nu.dot(Sinv).dot(nu))
        if not math.isfinite(d2) or d2 < 0.0:
            return GateDecision(False, d2, self.threshold, 2, NON_FINITE)
        if d2 >= self.threshold:
            return GateDecision(False, d2, self.threshold, 2, GATED)
        K = U.dot(Sinv)
        x = self.x + K.dot(nu)
        P = self.P - U.dot(Sinv).dot(U.T)
        P_rL = self.P_rL - K.dot(H_r.dot(self.P_rL) + H_l.dot(self.map.C[self.map.columns(mid)]))
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P)) and np.all(np.isfinite(P_rL))):
            return GateDecision(False, d2, self.threshold, 2, NON_FINITE)
        x[2] = wrap_angle(x[2])
        self.x, self.P, self.P_rL = x, 0.5 * (P + P.T), P_rL
        return GateDecision(True, d2, self.threshold, 2, ACCEPTED)

    def update_batch(self, ys, Rs, mids):
        """The sightings of one frame in order, each linearised at the state the previous one
        left (as :meth:`TurtlebotEkfSlam.update_batch`); their decisions."""
        return [self.update(y, R, mid) for y, R, mid in zip(ys, Rs, mids)]

    def add_landmark(self, mid, y, R):
        """Put a new landmark into the map at ``r ⊕ y``: its covariance and its correlations
        with the robot and the other landmarks follow from the robot's (Schmidt augmentation:
        from then on a consider parameter like the others)."""
        c, s = math.cos(self.x[2]), math.sin(self.x[2])
        rot = np.array([[c, -s], [s, c]])
        y = np.asarray(y, dtype=float)
        J_r = np.array([[1.0, 0.0, -s * y[0] - c * y[1]], [0.0, 1.0, c * y[0] - s * y[1]]])
        mean = self.x[:2] + rot.dot(y)
        cov = J_r.dot(self.P).dot(J_r.T) + rot.dot(R).dot(rot.T)
        self.map.add(mid, mean, cov, J_r.dot(self.P_rL))
        self.P_rL = np.hstack([self.P_rL, self.P.dot(J_r.T)])

    def joint_covariance(self):
        """The covariance of ``(r, L)``, (3 + 2n, 3 + 2n) (for tests and tools)."""
        n2 = self.map.C.shape[0]
        out = np.zeros((3 + n2, 3 + n2))
        out[:3, :3] = self.P
        out[:3, 3:] = self.P_rL
        out[3:, :3] = self.P_rL.T
        out[3:, 3:] = self.map.C
        return out
