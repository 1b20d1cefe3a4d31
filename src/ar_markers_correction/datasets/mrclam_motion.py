"""The EKF's motion model on MRCLAM commands, for a batch smoother built on the same noise models.

ROS-free.  :func:`command_pieces` turns a
:class:`~ar_markers_correction.datasets.mrclam.Conversion`'s commands into the pieces the EKF
integrates; :func:`preintegrate` gives the pose increments and covariances between two
instants (the odometry factors of ``bench/mrclam_smoother.py``).
"""
import numpy as np

from ar_markers_correction.core.motion_model import MotionModel
from ar_markers_correction.core.pipeline import merge_params
from ar_markers_correction.filters import TurtlebotVelocityEkf, VelocityIntegrator


def command_pieces(conv, ekf_params):
    """The odometry as the EKF integrates it: pieces ``(a, b, vx, w)`` (arrays (N-1,)).

    With ``core.pipeline`` options ``odom_twist_hold: next``, ``odom_delay``,
    ``odom_twist_scale`` and ``max_dt``: command ``k`` (scaled) holds over
    ``[t_k + delay, t_{k+1} + delay]``; a piece longer than ``max_dt`` integrates only
    ``max_dt`` of it, as the EKF does. Duplicate stamps are dropped (the EKF's
    ``odom_stale``).
    """
    p = merge_params(ekf_params)
    if p['odom_twist_hold'] != 'next':
        raise ValueError('command_pieces: the MRCLAM model holds each command until the next '
                         "(odom_twist_hold: next), got %r" % (p['odom_twist_hold'],))
    t = np.asarray(conv.odom_t, dtype=float)
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, v, w = t[keep], np.asarray(conv.odom_v)[keep], np.asarray(conv.odom_w)[keep]
    sv, _, sw = [float(s) for s in p['odom_twist_scale']]
    d = float(p['odom_delay'])
    return t[:-1] + d, t[1:] + d, sv * v[:-1], sw * w[:-1]


def preintegrate(pieces, key_times, ekf_params, sample_times=None):
    """Pose increments and covariances between consecutive ``key_times``.

    The pipeline's own integration (:class:`core.motion_model.MotionModel` with
    ``integrator_noise: velocity`` and :class:`filters.VelocityIntegrator`): per piece of
    ``dt``, ``P ← A P Aᵀ + B diag(σ²) Bᵀ τ/dt``, ``x ← x + B u``, the lateral velocity 0
    with its σ; of a piece longer than ``max_dt`` only its first ``max_dt`` moves the robot,
    as in the EKF. Each interval starts at ``x = 0``, ``P = 0``.

    Parameters
    ----------
    pieces : tuple of arrays
        :func:`command_pieces`.
    key_times : array_like, shape (K,)
        Increasing; the increments are over ``[key_times[i], key_times[i+1]]``.
    ekf_params : dict
        The EKF overrides (``config/mrclam.yaml`` ``ekf``).
    sample_times : array_like, optional
        Increasing stamps at which the increment from the latest key time is recorded too
        (for a dense trajectory).

    Returns
    -------
    inc : ndarray (K-1, 3), cov : ndarray (K-1, 3, 3)
    samples : list of (stamp, key index, increment (3,)) for ``sample_times`` inside
        ``[key_times[0], key_times[-1]]``.
    """
    p = merge_params(ekf_params)
    if p['integrator_noise'] != 'velocity':
        raise ValueError("preintegrate: needs integrator_noise: velocity, got %r"
                         % (p['integrator_noise'],))
    motion = MotionModel(p, TurtlebotVelocityEkf, VelocityIntegrator)
    keys = np.asarray(key_times, dtype=float)
    walk = _PieceWalk(pieces, sample_times, keys[0] if keys.size else 0.0, motion)
    n = keys.size
    inc = np.zeros((max(n - 1, 0), 3))
    cov = np.zeros((max(n - 1, 0), 3, 3))
    for k in range(n - 1):
        inc[k], P = walk.interval(k, keys[k], keys[k + 1])
        cov[k] = 0.5 * (P + P.T)
    return inc, cov, walk.samples


class _PieceWalk(object):
    """The command pieces and the sample stamps, walked interval by interval."""

    def __init__(self, pieces, sample_times, t0, motion):
        self.a, self.b, self.v, self.w = [np.asarray(x, dtype=float) for x in pieces]
        self.samples_t = np.asarray(sample_times if sample_times is not None else [],
                                    dtype=float)
        self.motion = motion
        self.samples = []
        self.si = int(np.searchsorted(self.samples_t, t0, side='left'))
        self.pi = max(0, int(np.searchsorted(self.b, t0, side='right')) - 1)

    def _record(self, k, t_lo, t_hi, cur, x):
        """The dense samples up to ``cur`` (inside ``[t_lo, t_hi]``)."""
        st = self.samples_t
        while self.si < st.size and st[self.si] <= cur and st[self.si] <= t_hi:
            if st[self.si] >= t_lo:
                self.samples.append((float(st[self.si]), k, x.copy()))
            self.si += 1

    def interval(self, k, t_lo, t_hi):
        """The increment (3,) and its covariance (3, 3) over ``[t_lo, t_hi]``."""
        integ = self.motion.new_integrator()
        integ.P = np.zeros((3, 3))
        cur = t_lo
        while True:
            self._record(k, t_lo, t_hi, cur, np.array(integ.get_x(), dtype=float))
            if cur >= t_hi:
                break
            while self.pi < self.a.size and self.b[self.pi] <= cur:
                self.pi += 1
            if self.pi >= self.a.size:
                cur = t_hi                  # no command left: nothing moves
                continue
            a = self.a[self.pi]
            if a > cur:                     # a gap in the commands: nothing moves until a
                cur = min(a, t_hi)
                continue
            end = min(self.b[self.pi], t_hi)
            if self.si < self.samples_t.size and cur < self.samples_t[self.si] < end:
                end = self.samples_t[self.si]
            # the EKF integrates at most max_dt of one piece: what lies inside it
            start, stop = cur, min(end, a + self.motion.max_dt)
            if stop > start:
                self.motion.integrate_piece(integ, start, stop,
                                            np.array([self.v[self.pi], 0.0, self.w[self.pi]]))
            cur = end
        return np.array(integ.get_x(), dtype=float), np.array(integ.get_P(), dtype=float)
