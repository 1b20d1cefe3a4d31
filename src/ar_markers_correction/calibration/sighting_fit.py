"""The sighting noise of a recorded run, estimated against its ground truth (ROS-free).

The EKF reads the camera's noise as two standard deviations of a corrected sighting
(``measurement_cov_frame: ray``): ``polyZ_dev(|z'|)`` along the line of sight and
``polyX_dev(|x'|)`` across it (``poly2``, :mod:`core.calibration_model`), and it treats the
sightings as independent. With the true robot pose (motion capture) and the true landmark
positions (a surveyed map) every sighting has an error along and across its ray
(:func:`ray_errors`); from those errors:

1. **Shape**: the robust std (1.4826 MAD) of the error in bins of ``|z'|`` (along) and
   ``|x'|`` (across), fitted with :func:`calibration.fit.fit_poly2` (:func:`binned_robust_std`).
   The robust std follows the Gaussian core of the errors, not the misreads and reflections.
2. **Scale**: the errors normalised by that shape, ``ε = e / σ_shape``, those beyond
   :data:`OUTLIER` (5) left out (the EKF's χ² gate refuses them); the maximum-likelihood
   variance of a zero-mean Gaussian with the fixed shape is then ``s² = mean(ε²)``
   (heavier tails than a Gaussian's make it > 1).
3. **Correlation**: the EKF fuses N sightings of a landmark as N independent pieces of
   information; when the errors of one landmark's sightings are correlated in time (a range
   bias that moves slowly with the viewpoint) the information of the N is overstated by the
   factor ``κ = Var(Σ ε) / Σ Var(ε) = 1 + 2 Σ_{i<j} ρ(t_j − t_i)`` (the variance inflation
   of a correlated mean; 1 for independent errors, N for a constant bias). It is estimated
   from the pairs of sightings of the same landmark in the same run,
   ``κ = 1 + 2 Σ_{pairs, |Δt| < L} ε_i ε_j / Σ ε_i²`` (:func:`correlation_factor`), summed
   over the lags where the errors are still correlated: ``L`` is the first lag bin (doubling
   widths from 0.1 s, :data:`LAG_EDGES`) from which the autocorrelation ``ρ`` (mean
   ``ε_i ε_j`` over its pairs / mean ``ε²``) stays below :data:`RHO_FLOOR` (0.05) for two
   bins, beyond which the sum only adds noise.

The σ the EKF should use so that a track of sightings carries the information it really
has is then ``σ_shape · sqrt(s² κ)``: the deviation polynomials are the shape's times that
factor (:func:`fit_sighting_noise`). The one-sighting error is then over-stated by
``sqrt(κ)``: the price of a white-noise filter on coloured noise (a consistent treatment
would estimate the bias as a state). Decision and figures: README, "Noise from data".
"""
import numpy as np

from ar_markers_correction.calibration.fit import fit_poly2
from ar_markers_correction.core.calibration_model import poly2

#: |ε| above this (normalised by the robust shape) is an outlier: not in the scale or κ.
OUTLIER = 5.0
#: Autocorrelation below which the lag sum of κ stops.
RHO_FLOOR = 0.05
#: Lag bins (s) of the autocorrelation: doubling from 0.1 s to ~410 s.
LAG_EDGES = np.concatenate([[0.0], 0.1 * 2.0 ** np.arange(13)])
#: Default bins of |x'| (across) and |z'| (along), m.
EDGES_X = np.arange(0.0, 3.01, 0.25)
EDGES_Z = np.arange(0.0, 9.01, 0.5)


def robust_std(e):
    """1.4826 × the median absolute deviation from the median (a std robust to outliers)."""
    e = np.asarray(e, dtype=float)
    if e.size == 0:
        return float('nan')
    return float(1.4826 * np.median(np.abs(e - np.median(e))))


def binned_robust_std(v, e, edges, min_count=20):
    """Robust std of ``e`` in bins of ``v``: ``(bin centres (median v), std, count)``, bins
    with fewer than ``min_count`` samples left out."""
    v = np.asarray(v, dtype=float)
    e = np.asarray(e, dtype=float)
    centres, stds, counts = [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (v >= a) & (v < b)
        if np.sum(sel) >= min_count:
            centres.append(float(np.median(v[sel])))
            stds.append(robust_std(e[sel]))
            counts.append(int(np.sum(sel)))
    return np.array(centres), np.array(stds), np.array(counts)


def ray_errors(measured, true):
    """Errors of planar sightings along and across the measured line of sight.

    Parameters
    ----------
    measured, true : array_like, shape (N, 2)
        ``(x', z')`` in the camera's optical frame (x' right, z' forward), measured (after
        the bias correction the EKF sees) and true.

    Returns
    -------
    (along, across) : ndarray (N,)
        The error ``measured − true`` projected on the unit ray ``(x', z') / |(x', z')|``
        and on its perpendicular ``(z', −x') / |...|``.
    """
    m = np.asarray(measured, dtype=float).reshape(-1, 2)
    d = m - np.asarray(true, dtype=float).reshape(-1, 2)
    r = np.hypot(m[:, 0], m[:, 1])
    along = (d[:, 0] * m[:, 0] + d[:, 1] * m[:, 1]) / r
    across = (d[:, 0] * m[:, 1] - d[:, 1] * m[:, 0]) / r
    return along, across


def lag_autocorrelation(t, group, eps, edges=LAG_EDGES):
    """Autocorrelation of ``eps`` between the sightings of one group, by lag.

    Parameters
    ----------
    t, group, eps : array_like (N,)
        Stamps (s), group keys (one per landmark and run: only pairs in one group count),
        normalised errors.
    edges : array_like
        Lag bin edges (s).

    Returns
    -------
    (rho, pairs, sums) : ndarray (len(edges) - 1,)
        ``mean(ε_i ε_j) / mean(ε²)`` of each bin's pairs (NaN without pairs), the pair
        counts, and ``Σ ε_i ε_j`` per bin.
    """
    t, eps = np.asarray(t, dtype=float), np.asarray(eps, dtype=float)
    group = np.asarray(group)
    nb = len(edges) - 1
    sums, pairs = np.zeros(nb), np.zeros(nb)
    order = np.lexsort((t, group))                 # each group's sightings together, in time
    ts, gs, es = t[order], group[order], eps[order]
    for k in range(1, ts.size):
        dt = ts[k:] - ts[:-k]
        ok = (gs[k:] == gs[:-k]) & (dt < edges[-1])
        if not ok.any():
            break                  # a pair k + 1 apart in one group is farther than one k apart
        b = np.searchsorted(edges, dt[ok], side='right') - 1
        sums += np.bincount(b, weights=(es[k:] * es[:-k])[ok], minlength=nb)[:nb]
        pairs += np.bincount(b, minlength=nb)[:nb]
    var = float(np.mean(eps ** 2)) if eps.size else float('nan')
    with np.errstate(invalid='ignore', divide='ignore'):
        rho = sums / pairs / var
    return rho, pairs, sums


def correlation_factor(t, group, eps, edges=LAG_EDGES, rho_floor=RHO_FLOOR):
    """``(κ, L)``: the variance inflation of a group's summed information and the lag (s)
    where its sum stopped: the lower edge of the first bin from which ``ρ`` stays below
    ``rho_floor`` for two bins with pairs (one estimate below it among larger ones is
    noise); the last edge if none. Bins without pairs are skipped. See the module
    docstring."""
    rho, _, sums = lag_autocorrelation(t, group, eps, edges)
    held = [j for j in range(len(rho)) if np.isfinite(rho[j])]     # bins with pairs
    stop = len(rho)
    for n, j in enumerate(held):
        if rho[j] < rho_floor and (n + 1 == len(held) or rho[held[n + 1]] < rho_floor):
            stop = j
            break
    kappa = 1.0 + 2.0 * float(np.sum(sums[:stop])) / float(np.sum(np.asarray(eps) ** 2))
    return max(kappa, 1.0), float(edges[stop])


def _shape_fit(centres, stds):
    """``poly2`` coefficients through the binned robust stds: quadratic from 3 bins on,
    a line through 2, a constant from 1 (a short run covers few distances)."""
    if centres.size >= 3:
        return fit_poly2(centres, stds)
    if centres.size == 2:
        slope = (stds[1] - stds[0]) / (centres[1] - centres[0])
        return np.array([0.0, slope, stds[0] - slope * centres[0]])
    if centres.size == 1:
        return np.array([0.0, 0.0, stds[0]])
    raise ValueError('too few sightings for the deviation fit: no bin holds 20')


def _axis_fit(v, e, t, group, edges):
    """Shape, scale and κ of one axis (see :func:`fit_sighting_noise`)."""
    c, s, n = binned_robust_std(np.abs(v), e, edges)
    shape = _shape_fit(c, s)
    sig = np.maximum(poly2(shape, np.abs(v)), 1e-3)
    eps = np.asarray(e, dtype=float) / sig
    keep = np.abs(eps) <= OUTLIER
    scale2 = float(np.mean(eps[keep] ** 2))
    kappa, lag = correlation_factor(np.asarray(t)[keep], np.asarray(group)[keep], eps[keep])
    factor = float(np.sqrt(scale2 * kappa))
    return {'shape': [float(x) for x in shape], 'scale2': scale2, 'kappa': kappa,
            'lag': lag, 'factor': factor, 'poly': [float(x) * factor for x in shape],
            'outliers': int(np.sum(~keep)), 'bins': [list(r) for r in zip(c, s, n)]}


def fit_sighting_noise(x, z, along, across, t, group, edges_x=EDGES_X, edges_z=EDGES_Z):
    """The EKF's deviation polynomials from sighting errors against the truth.

    Parameters
    ----------
    x, z : array_like (N,)
        Corrected optical ``x'``, ``z'`` of each sighting (m).
    along, across : array_like (N,)
        Its errors (:func:`ray_errors`).
    t, group : array_like (N,)
        Stamps (s) and groups (landmark and run) for the correlation.

    Returns
    -------
    dict
        ``polyX_dev`` (σ across, of ``|x'|``), ``polyZ_dev`` (σ along, of ``|z'|``), and per
        axis (``across``, ``along``) ``shape`` (the robust fit), ``scale2``, ``kappa``,
        ``lag``, ``factor`` (``sqrt(scale2 κ)``), ``poly``, ``outliers``, ``bins``; ``n``.
    """
    ac = _axis_fit(x, across, t, group, edges_x)
    al = _axis_fit(z, along, t, group, edges_z)
    return {'polyX_dev': ac['poly'], 'polyZ_dev': al['poly'], 'across': ac, 'along': al,
            'n': int(np.size(along))}


def truth_at(truth_t, truth_pose, t, max_gap):
    """The true pose (N, 3) at the stamps ``t`` (linear interpolation, yaw unwrapped); NaN rows
    outside the truth or where its bracketing samples are more than ``max_gap`` s apart."""
    tt = np.asarray(truth_t, dtype=float)
    pose = np.asarray(truth_pose, dtype=float).reshape(-1, 3)
    t = np.asarray(t, dtype=float)
    yaw = np.unwrap(pose[:, 2])
    out = np.column_stack([np.interp(t, tt, pose[:, 0]), np.interp(t, tt, pose[:, 1]),
                           np.interp(t, tt, yaw)])
    k = np.clip(np.searchsorted(tt, t), 1, max(tt.size - 1, 1))
    bad = (t < tt[0]) | (t > tt[-1]) | (tt[k] - tt[k - 1] > max_gap)
    out[bad] = np.nan
    return out


def sightings_against_truth(frames, truth, model, mount, accepted_ids=None, max_range=None,
                            max_gap=0.2):
    """Every usable sighting of a run, corrected as the EKF sees it, against the truth.

    Parameters
    ----------
    frames : iterable of ``(t, [(id, x, y, z), ...])``
        The detections (camera optical frame, as on ``/ar_detector/ar_markers``).
    truth : dict
        ``t`` (M,), ``pose`` (M, 3) of the robot (``map`` → ``base_link``) and
        ``landmarks`` ``{id: (x, y)}`` (the surveyed map).
    model : core.calibration_model.CalibrationModel
        The bias correction applied first (the corrector's).
    mount : (R, t)
        ``base_link`` ← camera optical (:func:`core.pipeline_runner.mount_transform`); the
        camera is taken as level: the landmark at the camera's height.
    accepted_ids, max_range, max_gap
        The corrector's id list (None: all) and its gate on the corrected ``z'`` (None: none);
        sightings whose truth has a gap longer than ``max_gap`` s are left out.

    Returns
    -------
    dict of ndarray (K,)
        ``t``, ``id``, corrected ``x``, ``z`` and true ``x_true``, ``z_true`` (optical).
    """
    rows = [(t, i, x, y, z) for t, dets in frames for (i, x, y, z) in dets
            if i in truth['landmarks'] and (accepted_ids is None or i in accepted_ids)]
    cols = np.array(rows, dtype=float).reshape(-1, 5)
    xc, _, zc = model.correct(cols[:, 2], cols[:, 3], cols[:, 4])
    pose = truth_at(truth['t'], truth['pose'], cols[:, 0], max_gap)
    lm = np.array([truth['landmarks'][int(i)] for i in cols[:, 1]]).reshape(-1, 2)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    dx, dy = lm[:, 0] - pose[:, 0], lm[:, 1] - pose[:, 1]
    R, tm = mount
    base = np.column_stack([c * dx + s * dy, -s * dx + c * dy, np.full(len(dx), tm[2])])
    opt = (base - tm).dot(np.asarray(R))          # rows: R^T (p - t)
    ok = np.all(np.isfinite(pose), axis=1) & (zc > 0.0)
    if max_range is not None:
        ok &= zc <= max_range
    out = {'t': cols[:, 0], 'id': cols[:, 1].astype(int), 'x': xc, 'z': zc,
           'x_true': opt[:, 0], 'z_true': opt[:, 2]}
    return dict((k, np.asarray(v)[ok]) for k, v in out.items())
