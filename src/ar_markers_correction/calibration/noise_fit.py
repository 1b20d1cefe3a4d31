"""The odometry noise of a recorded run, estimated against its ground truth (ROS-free).

The EKF's ``integrator_noise: velocity`` model (:class:`core.motion_model.VelocityNoise`):
the twist error is white noise whose average over τ (``twist_noise_averaging``) has the std
``σ = twist_sigma_linear · [|vx|, |vx|, |w|] + twist_sigma_constant``, so a piece of ``dt``
adds ``τ σ² dt`` to the variance of the increment along each body axis (forward, sideways,
heading). Over a window of odometry pieces the variance of one axis is then

    ``V(a, b) = τ Σ (a s + b)² dt = τ (a² S₂ + 2ab S₁ + b² S₀)``,

``s`` the piece's ``|vx|`` (forward, sideways) or ``|w|`` (heading), ``S_k = Σ s^k dt``. The
maximum-likelihood ``(a, b)`` of an axis minimise ``Σ log V + r²/V`` over the windows, ``r``
the window's residual (the true increment − the odometry's, in the window's start frame): a
2-parameter problem per axis, solved here by a coarse log grid refined around its best
point, each round's grid two steps of the previous one wide (the likelihood is smooth and has
one minimum in practice; the grid bounds it away from 0; after the default 4 rounds the step
is 2e-5 decades). The sideways axis has no speed term
on a differential drive (``a = 0``).

The cross terms (a heading error moving the position) are left out of the fit; the full
covariance of :func:`datasets.mrclam_motion.preintegrate` is what the increment NEES before /
after (:func:`increment_nees`) is computed with.
"""
import math

import numpy as np

from ar_markers_correction.filters.angles import wrap_angle


def window_sums(pieces, keys, max_dt):
    """``S (K-1, 3 axes, 3)``: ``[S₀, S₁, S₂]`` of each window ``[keys[i], keys[i+1]]`` and
    axis (forward and sideways: ``s = |vx|``; heading: ``s = |w|``) over the pieces
    ``(a, b, vx, w)`` (arrays; of a piece longer than ``max_dt`` only its first ``max_dt``
    counts, as the EKF integrates it)."""
    a, b, v, w = [np.asarray(x, dtype=float) for x in pieces]
    end = np.minimum(b, a + max_dt)
    keys = np.asarray(keys, dtype=float)
    out = np.zeros((max(keys.size - 1, 0), 3, 3))
    for k in range(keys.size - 1):
        lo, hi = keys[k], keys[k + 1]
        dt = np.clip(np.minimum(end, hi) - np.maximum(a, lo), 0.0, None)
        for axis, s in enumerate((np.abs(v), np.abs(v), np.abs(w))):
            out[k, axis] = [dt.sum(), (s * dt).sum(), (s * s * dt).sum()]
    return out


def truth_increments(t, pose, keys):
    """Increments (K-1, 3) of the true trajectory (``t`` (M,), ``pose`` (M, 3)) between the
    ``keys``, in the frame of each window's start (poses interpolated linearly, the yaw
    unwrapped first)."""
    t = np.asarray(t, dtype=float)
    pose = np.asarray(pose, dtype=float)
    yaw = np.unwrap(pose[:, 2])
    at = np.column_stack([np.interp(keys, t, pose[:, 0]), np.interp(keys, t, pose[:, 1]),
                          np.interp(keys, t, yaw)])
    d = at[1:] - at[:-1]
    c, s = np.cos(at[:-1, 2]), np.sin(at[:-1, 2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1],
                            wrap_angle(d[:, 2])])


def _nll(r2, S, tau, a, b):
    V = tau * (a * a * S[:, 2] + 2.0 * a * b * S[:, 1] + b * b * S[:, 0])
    V = np.maximum(V, 1e-300)
    return float(np.sum(np.log(V) + r2 / V))


def fit_axis(r, S, tau, speed_term=True, grid=41, rounds=4):
    """Maximum-likelihood ``(a, b)`` of one axis: residuals ``r`` (N,), sums ``S`` (N, 3)
    (:func:`window_sums` of that axis), τ ``tau``. ``speed_term`` False: ``a = 0``."""
    r2 = np.asarray(r, dtype=float) ** 2
    S = np.asarray(S, dtype=float)
    a_grid = np.logspace(-4, 1, grid) if speed_term else np.zeros(1)
    b_grid = np.logspace(-5, 0, grid)
    best = None
    span = 0.15                        # decades: the coarse grid's step (5 / 40 = 0.125)
    for _ in range(rounds):
        for a in a_grid:
            for b in b_grid:
                f = _nll(r2, S, tau, a, b)
                if best is None or f < best[0]:
                    best = (f, a, b)
        _, a0, b0 = best
        a_grid = a0 * np.logspace(-span, span, 13) if speed_term else np.zeros(1)
        b_grid = b0 * np.logspace(-span, span, 13)
        span /= 6.0                    # each round's grid spans two steps of the last one's
    return float(best[1]), float(best[2])


def fit_odometry_noise(residuals, sums, tau):
    """``(twist_sigma_linear, twist_sigma_constant)`` (lists of 3) from the window residuals
    (N, 3) and their :func:`window_sums` (N, 3, 3)."""
    lin, const = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for axis in range(3):
        a, b = fit_axis(residuals[:, axis], sums[:, axis], tau, speed_term=axis != 1)
        lin[axis], const[axis] = a, b
    return lin, const


def increment_nees(residuals, covariances):
    """Per-window NEES ``rᵀ C⁻¹ r`` (N,) of the residuals (N, 3) with covariances (N, 3, 3)
    (3 dof: mean 3 when the covariances are right)."""
    return np.array([float(r.dot(np.linalg.solve(C, r)))
                     for r, C in zip(residuals, covariances)])


def axis_nees(residuals, covariances):
    """Mean of ``r_i² / C_ii`` per axis (3,) (1 each when right)."""
    var = np.array([np.diag(C) for C in covariances])
    return np.mean(np.asarray(residuals) ** 2 / var, axis=0)


def sigma_summary(lin, const, speeds):
    """σ of each axis at the typical ``speeds`` ``(|vx|, |w|)``: a readable comparison."""
    v, w = speeds
    return [lin[0] * v + const[0], lin[1] * v + const[1], lin[2] * w + const[2]]


def good_windows(truth_t, keys, max_gap):
    """Mask (K-1,) of the windows whose truth has no gap longer than ``max_gap`` s."""
    t = np.asarray(truth_t, dtype=float)
    gaps = np.diff(t)
    ok = np.ones(max(len(keys) - 1, 0), dtype=bool)
    big = np.nonzero(gaps > max_gap)[0]
    for g in big:
        lo, hi = t[g], t[g + 1]
        ok &= ~((np.asarray(keys[1:]) > lo) & (np.asarray(keys[:-1]) < hi))
    return ok & (np.asarray(keys[:-1]) >= t[0]) & (np.asarray(keys[1:]) <= t[-1])


def key_times(t0, t1, window):
    """Window boundaries every ``window`` s from ``t0`` to ``t1``."""
    n = int(math.floor((t1 - t0) / window))
    return t0 + window * np.arange(n + 1)


def odometry_pieces(t, v, w, params):
    """The pieces ``(a, b, vx, w)`` the EKF integrates from odometry messages (stamps ``t``,
    forward speeds ``v``, turn rates ``w``) with the pipeline options ``params``
    (``odom_twist_hold``: ``next`` — message k holds until message k+1; ``previous`` — it
    describes the interval ending at its stamp; ``odom_delay``, ``odom_twist_scale``).
    Repeated stamps are dropped (the EKF's ``odom_stale``)."""
    t, v, w = [np.asarray(x, dtype=float) for x in (t, v, w)]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, v, w = t[keep], v[keep], w[keep]
    sv, _, sw = [float(s) for s in params['odom_twist_scale']]
    d = float(params['odom_delay'])
    k = slice(None, -1) if params['odom_twist_hold'] == 'next' else slice(1, None)
    return t[:-1] + d, t[1:] + d, sv * v[k], sw * w[k]


def window_inflation(residuals, sums, tau, lin, const, t, group, window):
    """The correlation inflation of the window residuals, per axis (3,) each: ``(κ, L)``.

    The residuals normalised by the fitted model (``ε = r / sqrt(V(a, b))``, |ε| above
    :data:`calibration.sighting_fit.OUTLIER` left out) are correlated from window to window
    when the odometry's error is not white (a speed scale that drifts over a straight
    stretch): the EKF, integrating the windows as independent, then understates the error of
    a longer stretch by ``κ = 1 + 2 Σ ρ`` (:func:`calibration.sighting_fit.correlation_factor`,
    pairs of windows of one run (``group``) at start times ``t``, lag bins doubling from half
    a ``window``). The model's σ times ``sqrt(κ)`` keeps the variance of the summed increments
    right at the price of overstating one window's.
    """
    from ar_markers_correction.calibration.sighting_fit import OUTLIER, correlation_factor
    edges = np.concatenate([[0.0], window * 2.0 ** np.arange(-1, 11)])
    kappa, lag = np.ones(3), np.zeros(3)
    for axis in range(3):
        a, b, S = lin[axis], const[axis], sums[:, axis]
        V = tau * (a * a * S[:, 2] + 2.0 * a * b * S[:, 1] + b * b * S[:, 0])
        eps = residuals[:, axis] / np.sqrt(np.maximum(V, 1e-300))
        keep = np.abs(eps) <= OUTLIER
        kappa[axis], lag[axis] = correlation_factor(np.asarray(t)[keep],
                                                    np.asarray(group)[keep], eps[keep], edges)
    return kappa, lag
