"""The EKF's motion model on MRCLAM commands, for a batch smoother built on the same noise models.

ROS-free.  :func:`command_pieces` turns a
:class:`~ar_markers_correction.datasets.mrclam.Conversion`'s commands into the pieces the EKF
integrates; :func:`preintegrate` gives the pose increments and covariances between two
instants (the odometry factors of ``bench/mrclam_smoother.py``).
"""
import math

import numpy as np

from ar_markers_correction.core.pipeline import merge_params


def command_pieces(conv, ekf_params):
    """The odometry as the EKF integrates it: pieces ``(a, b, vx, w)`` (arrays (N-1,)).

    With ``ekf_pipeline`` options ``odom_twist_hold: next``, ``odom_delay``,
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

    The equations of :class:`filters.VelocityIntegrator` with ``ekf_pipeline``'s
    ``integrator_noise: velocity`` (``twist_sigma_*``, ``twist_noise_averaging``,
    ``integrator_Q_scale``): per piece of ``dt``, ``P ← A P Aᵀ + B diag(σ²) Bᵀ τ/dt``,
    ``x ← x + B u`` (the heading of the increment at the piece's start), the lateral
    velocity 0 with its σ.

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
    lin = np.asarray(p['twist_sigma_linear'], dtype=float)
    const = np.asarray(p['twist_sigma_constant'], dtype=float)
    tau = float(p['twist_noise_averaging']) * float(p['integrator_Q_scale'])
    max_dt = float(p['max_dt'])
    a_all, b_all, v_all, w_all = [np.asarray(x, dtype=float) for x in pieces]
    keys = np.asarray(key_times, dtype=float)
    samples_t = np.asarray(sample_times if sample_times is not None else [], dtype=float)
    n = keys.size
    inc = np.zeros((max(n - 1, 0), 3))
    cov = np.zeros((max(n - 1, 0), 3, 3))
    samples = []
    si = int(np.searchsorted(samples_t, keys[0], side='left')) if n else 0
    pi = max(0, int(np.searchsorted(b_all, keys[0], side='right')) - 1) if n else 0
    for k in range(n - 1):
        t_lo, t_hi = keys[k], keys[k + 1]
        x = np.zeros(3)
        P = np.zeros((3, 3))
        cur = t_lo
        while True:
            # record dense samples up to the current time
            while si < samples_t.size and samples_t[si] <= cur and samples_t[si] <= t_hi:
                if samples_t[si] >= t_lo:
                    samples.append((float(samples_t[si]), k, x.copy()))
                si += 1
            if cur >= t_hi:
                break
            while pi < a_all.size and b_all[pi] <= cur:
                pi += 1
            if pi >= a_all.size or a_all[pi] > cur:
                # no command covers [cur, ...): nothing moves until the next piece or key
                nxt = a_all[pi] if pi < a_all.size else t_hi
                cur = min(max(nxt, cur), t_hi)
                if pi >= a_all.size:
                    cur = t_hi
                continue
            end = min(b_all[pi], t_hi)
            if si < samples_t.size and cur < samples_t[si] < end:
                end = samples_t[si]
            # the EKF integrates at most max_dt of one piece: count what lies inside it
            used = max(0.0, min(end, a_all[pi] + max_dt) - max(cur, a_all[pi]))
            if used > 0.0:
                vx, w = v_all[pi], w_all[pi]
                c, s = math.cos(x[2]), math.sin(x[2])
                A = np.array([[1.0, 0.0, -used * s * vx], [0.0, 1.0, used * c * vx],
                              [0.0, 0.0, 1.0]])
                B = np.array([[c * used, -s * used, 0.0], [s * used, c * used, 0.0],
                              [0.0, 0.0, used]])
                sig = lin * np.abs([vx, vx, w]) + const
                P = A.dot(P).dot(A.T) + B.dot(np.diag(sig ** 2 * tau / used)).dot(B.T)
                x = x + B.dot([vx, 0.0, w])
            cur = end
        inc[k] = x
        cov[k] = 0.5 * (P + P.T)
    return inc, cov, samples
