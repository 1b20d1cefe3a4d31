"""Consistency of an estimate: the NEES and its chi-square bands (ROS-free).

``e_k^T P_k^-1 e_k`` with the raw error ``e_k = (x, y, wrap(yaw))_est - (x, y, yaw)_ref`` (the
covariance is about the ``map`` frame, which the truth shares; aligning would remove the very
error the covariance must account for).  A consistent filter has ``E[NEES] = dof`` (3 for the
pose, 2 for a landmark).  The band of the MEAN of ``N`` independent samples is
``[chi2_{(1-p)/2}(dof N), chi2_{(1+p)/2}(dof N)] / N``.  Consecutive poses of a filter are
strongly correlated (the effective number of independent samples is far below ``N``), so for a
trajectory that band is indicative only: it is much too narrow.
"""
import numpy as np

from ar_markers_correction.filters.gating import chi2_threshold


def nees(errors, covariances, rcond=1e-12):
    """Normalised estimation error squared ``e_k^T P_k^-1 e_k`` of each sample.

    Parameters
    ----------
    errors : array_like, shape (N, d)
        Estimate minus truth (angles already wrapped, see :func:`pose_errors`).
    covariances : array_like, shape (N, d, d)
        The estimate's covariances.
    rcond : float
        A covariance whose smallest eigenvalue is not above ``rcond`` times its largest (or
        that is not finite) is not positive definite: its sample gives NaN.

    Returns
    -------
    ndarray, shape (N,)
    """
    e = np.asarray(errors, dtype=float)
    e = e.reshape(e.shape[0], -1) if e.ndim else e.reshape(1, 1)
    n, d = e.shape
    p = np.asarray(covariances, dtype=float).reshape(n, d, d)
    out = np.full(n, np.nan)
    good = np.all(np.isfinite(p.reshape(n, -1)), axis=1) & np.all(np.isfinite(e), axis=1)
    if not np.any(good):
        return out
    ps = 0.5 * (p[good] + np.transpose(p[good], (0, 2, 1)))
    w, v = np.linalg.eigh(ps)
    pd = w[:, 0] > rcond * np.maximum(w[:, -1], 0.0)
    pd &= w[:, -1] > 0.0
    proj = np.einsum('nji,nj->ni', v, e[good])               # V^T e
    val = np.sum(proj * proj / np.where(w > 0.0, w, np.inf), axis=1)
    idx = np.flatnonzero(good)
    out[idx[pd]] = val[pd]
    return out


def nees_band(n, dof, probability=0.95):
    """Two-sided ``probability`` band of the MEAN of ``n`` independent chi2(``dof``) values.

    ``n * mean ~ chi2(dof * n)``, so the band is
    ``[chi2_{(1-p)/2}(dof n) / n, chi2_{(1+p)/2}(dof n) / n]``.  For correlated samples
    (consecutive filter poses) it is too narrow: indicative only.

    Returns
    -------
    lo, hi : float
        NaN, NaN when ``n < 1``.
    """
    n = int(n)
    if n < 1:
        return float('nan'), float('nan')
    a = (1.0 - probability) / 2.0
    k = dof * n
    return chi2_threshold(a, k) / n, chi2_threshold(1.0 - a, k) / n


def nees_summary(values, dof, probability=0.95):
    """Summary of NEES values (NaN entries are counted as invalid and left out).

    Returns
    -------
    dict
        ``dof``, ``n`` (valid samples), ``n_invalid``, ``mean``, ``median``,
        ``band`` ([lo, hi] of the mean, :func:`nees_band`), ``mean_in_band`` (bool),
        ``sample_band`` ([lo, hi] of one sample) and ``fraction_in_sample_band``.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    ok = v[np.isfinite(v)]
    lo, hi = nees_band(ok.size, dof, probability)
    s_lo, s_hi = nees_band(1, dof, probability)
    nan = float('nan')
    mean = float(np.mean(ok)) if ok.size else nan
    return {'dof': int(dof), 'probability': float(probability), 'n': int(ok.size),
            'n_invalid': int(v.size - ok.size), 'mean': mean,
            'median': float(np.median(ok)) if ok.size else nan,
            'band': [lo, hi], 'mean_in_band': bool(ok.size and lo <= mean <= hi),
            'sample_band': [s_lo, s_hi],
            'fraction_in_sample_band': (float(np.mean((ok >= s_lo) & (ok <= s_hi)))
                                        if ok.size else nan)}


def monte_carlo_nees(runs, dof, probability=0.95):
    """The stamp-by-stamp mean NEES of ``N`` independent runs against its band.

    Parameters
    ----------
    runs : sequence of array_like, each shape (K_i,)
        The NEES at each stamp of each run, the stamps the same in every run up to the
        shortest run's length ``K``: the runs are cut to ``K`` stamps.  A NaN NEES makes its
        stamp's mean NaN: outside the band, and ``average`` and ``largest`` NaN.
    dof : int
        Degrees of freedom of one NEES value.
    probability : float
        Of the band, :func:`nees_band` ``(N, dof, probability)``.

    Returns
    -------
    dict
        ``n`` (runs), ``stamps`` (``K``), ``mean`` (ndarray (K,): the N-run mean at each
        stamp), ``band`` ([lo, hi]), ``average`` (the time average of ``mean``), ``inside``
        (the fraction of the stamps whose ``mean`` is inside the band), ``final``
        (``mean[-1]``) and ``largest`` (its largest value).

    Raises
    ------
    ValueError
        No run, or a run without a stamp.
    """
    runs = [np.asarray(r, dtype=float).reshape(-1) for r in runs]
    if not runs or min(r.size for r in runs) == 0:
        raise ValueError('monte_carlo_nees needs at least one run with at least one stamp, '
                         'got %d runs' % len(runs))
    k = min(r.size for r in runs)
    mean = np.mean([r[:k] for r in runs], axis=0)
    lo, hi = nees_band(len(runs), dof, probability)
    return {'n': len(runs), 'stamps': int(k), 'mean': mean, 'band': [lo, hi],
            'average': float(np.mean(mean)), 'inside': float(np.mean((mean >= lo) & (mean <= hi))),
            'final': float(mean[-1]), 'largest': float(np.max(mean))}
