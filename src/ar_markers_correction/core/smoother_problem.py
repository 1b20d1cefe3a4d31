"""The smoothing problem of a recorded run: key poses, odometry factors, sightings, priors.

:func:`build_problem` turns a :class:`history.RunHistory` into a :class:`Problem` of plain
arrays, term for term the EKF's own problem: key poses at the start, at every frame and at
least every ``key_spacing`` seconds (at odometry stamps: a single odometry piece the EKF
integrated whole is never split); between consecutive keys the odometry pieces integrated by
the pipeline's own integrator, as the factor ``e = (⊖x_k ⊕ x_{k+1}) - Δ`` with information
``P_Δ⁻¹``; every sighting with the EKF's measurement model ``e = Rot(ψ_k)ᵀ (l_j - p_k) - y``
and information ``R⁻¹``; a prior on the first pose (the EKF's ``P0``) and on each landmark of a
prior map, every other landmark a vague prior. ``docs/decisions.md`` ("Smoothing a run").
"""
import math

import numpy as np

from ar_markers_correction.core.transforms import se2_compose as _compose

VAGUE_LANDMARK_SIGMA = 1000.0   # m, the prior of a landmark without a prior map entry
INCREMENT_JITTER = 1e-9   # added to each increment covariance (a zero-length interval)
COVARIANCE_JITTER = 1e-12  # floor of the prior and sighting variances before inverting them


class Problem(object):
    """The smoothing problem of one run (see the module docstring); plain arrays."""

    def __init__(self):
        self.key_t = None        # (K,)
        self.init_pose = None    # (K, 3)
        self.inc = None          # (K-1, 3)
        self.inc_info = None     # (K-1, 3, 3)
        self.prior_pose = None   # (3,)
        self.prior_info = None   # (3, 3)
        self.lm_ids = []         # M ids
        self.init_lm = None      # (M, 2)
        self.lm_prior = None     # (M, 2)
        self.lm_prior_info = None  # (M, 2, 2)
        self.s_key = None        # (n,) key of each sighting
        self.s_lm = None         # (n,) landmark index
        self.s_y = None          # (n, 2)
        self.s_R = None          # (n, 2, 2)
        self.s_info = None       # (n, 2, 2)
        self.samples = None      # (t (N,), key (N,), increment since the key (N, 3), cov)


def key_times(t0, t_end, frame_times, spacing, boundaries=None):
    """Keys: ``t0``, every frame stamp, ``t_end``, and fillers so that no gap exceeds
    ``spacing`` (s; ``None`` or <= 0: no fillers).

    ``boundaries`` (sorted stamps, optional): fillers are taken only from these (the ends of
    the odometry pieces), so that a filler never splits a piece the EKF integrated whole —
    splitting one would change its Euler step and, with the per-message twist noise, its
    covariance. Each filler is then the latest boundary within ``spacing`` of the previous
    key (the earliest one after it when none is), and a gap exceeds ``spacing`` only where a
    single piece does.
    """
    keys = [float(t0)]
    bnd = None if boundaries is None else np.asarray(boundaries, dtype=float)
    for t in sorted(set(float(f) for f in frame_times if t0 < f <= t_end)) + [float(t_end)]:
        if t <= keys[-1]:
            continue
        if spacing and spacing > 0 and bnd is None:
            n = int(math.ceil((t - keys[-1]) / spacing - 1e-9))
            step = (t - keys[-1]) / max(n, 1)
            base = keys[-1]
            for i in range(1, n):
                keys.append(base + i * step)
        elif spacing and spacing > 0:
            while t - keys[-1] > spacing:
                i = int(np.searchsorted(bnd, keys[-1] + spacing, side='right')) - 1
                if i < 0 or bnd[i] <= keys[-1]:
                    i = int(np.searchsorted(bnd, keys[-1], side='right'))
                if i >= len(bnd) or bnd[i] >= t:
                    break
                keys.append(float(bnd[i]))
        keys.append(t)
    return np.array(keys)


def build_problem(history, new_integrator, integrate_piece, landmarks=None,
                  key_spacing=1.0, inflations=False):
    """The :class:`Problem` of a :class:`history.RunHistory`.

    Parameters
    ----------
    new_integrator : callable
        ``() -> integrator`` (``get_x()``, ``get_P()``): a fresh increment integrator.
    integrate_piece : callable
        ``(integrator, start, end, twist, extra)``: integrate one piece, as the EKF did.
    landmarks : dict, optional
        ``{id: (mean, cov)}``, the EKF's final map: the initial landmark estimates (ids it
        lacks start at their first sighting).
    key_spacing : float
        s, the longest interval between two keys.
    inflations : bool
        Add the EKF's lost-robot inflations to the odometry factors (off by default,
        ``docs/decisions.md``).
    """
    if not history.pieces:
        raise ValueError('the run history is empty: nothing to smooth')
    pb = Problem()
    # a frame stamped before the first odometry was applied at the initial pose: at t0
    frames = [(max(f[0], history.t0),) + tuple(f[1:]) for f in history.frames
              if f[0] <= history.t_end]
    keys = key_times(history.t0, history.t_end, [f[0] for f in frames], key_spacing,
                     [p[1] for p in history.pieces])
    frame_keys = set(f[0] for f in frames) | {history.t0}
    pb.key_t = keys
    pb.inc, inc_cov, pb.samples = _increments(history, keys, frame_keys, new_integrator,
                                              integrate_piece)
    pb.init_pose = _initial_poses(keys, frames, pb.inc, history.pose0)
    pb.prior_pose = history.pose0.copy()
    pb.prior_info = _information(history.cov0)
    if inflations:
        _add_inflations(inc_cov, keys, frames, pb.init_pose)
    cov = 0.5 * (inc_cov + np.transpose(inc_cov, (0, 2, 1))) + np.eye(3) * INCREMENT_JITTER
    pb.inc_info = np.linalg.inv(cov)
    _add_landmarks_and_sightings(pb, history, frames, landmarks or {})
    return pb


def _increments(history, keys, frame_keys, new_integrator, integrate_piece):
    """The odometry between consecutive keys, integrated as the EKF did: ``inc`` (K-1, 3),
    its covariance (K-1, 3, 3) and the samples at every piece end (the EKF's pose times,
    each as key ⊕ integrated since): ``(t, key, increment, cov)``."""
    K = len(keys)
    inc = np.zeros((K - 1, 3))
    inc_cov = np.zeros((K - 1, 3, 3))
    k = 0
    integ = new_integrator()
    samples_t, samples_k = [history.t0], [0]
    samples_d = [np.array(integ.get_x(), dtype=float)]
    samples_c = [np.array(integ.get_P(), dtype=float)]
    for a, b, v, extra in history.pieces:
        start = a
        while k < K - 1 and keys[k + 1] <= b:
            end = keys[k + 1]
            if end > start:
                integrate_piece(integ, start, end, v, extra)
            inc[k] = integ.get_x()
            inc_cov[k] = integ.get_P()
            start = end
            k += 1
            integ = new_integrator()
            if end not in frame_keys and hasattr(integ, 'P'):
                # the EKF restarts its integrator (P0) at frames only: a filler adds nothing
                integ.P = np.zeros_like(np.asarray(integ.P, dtype=float))
        if b > start:
            integrate_piece(integ, start, b, v, extra)
        samples_t.append(b)
        samples_k.append(k)
        samples_d.append(np.array(integ.get_x(), dtype=float))
        samples_c.append(np.array(integ.get_P(), dtype=float))
    if k != K - 1:
        raise RuntimeError('keys beyond the recorded odometry (%d of %d)' % (k, K - 1))
    samples = (np.array(samples_t), np.array(samples_k, dtype=int), np.array(samples_d),
               np.array(samples_c))
    return inc, inc_cov, samples


def _initial_poses(keys, frames, inc, pose0):
    """Initial key poses (K, 3): the filter's pose after each frame, odometry in between."""
    filtered = dict((f[0], f[2]) for f in frames)
    init = np.zeros((len(keys), 3))
    init[0] = filtered.get(keys[0], pose0)
    for i in range(1, len(keys)):
        init[i] = filtered.get(keys[i], _compose(init[i - 1], inc[i - 1]))
    return init


def _add_inflations(inc_cov, keys, frames, init):
    """The EKF's lost-robot inflations as extra noise on the pose at that frame, i.e. on the
    odometry factor into it (moved into the factor's frame, the previous key's); in place."""
    key_pos = dict((t, i) for i, t in enumerate(keys))
    for f in frames:
        k = key_pos[f[0]]
        if f[3] is not None and k > 0:
            c, sn = math.cos(init[k - 1][2]), math.sin(init[k - 1][2])
            T = np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]])
            inc_cov[k - 1] = inc_cov[k - 1] + T.dot(f[3]).dot(T.T)


def _add_landmarks_and_sightings(pb, history, frames, landmarks):
    """Landmarks (a prior-map entry, the EKF's final estimate or the first sighting as the
    initial value; ids seen once and not in the EKF's map are left out) and sightings."""
    key_index = dict((t, i) for i, t in enumerate(pb.key_t))
    sightings = [(key_index[f[0]], i, y, R) for f in frames for i, y, R in f[1]]
    counts = {}
    for _, i, _, _ in sightings:
        counts[i] = counts.get(i, 0) + 1
    ids = sorted(set(history.prior_landmarks) | set(i for i, n in counts.items()
                                                    if n >= 2 or i in landmarks))
    index = dict((i, j) for j, i in enumerate(ids))
    _landmark_priors(pb, history, ids, index, landmarks, sightings)
    used = [s for s in sightings if s[1] in index]
    pb.s_key = np.array([s[0] for s in used], dtype=int)
    pb.s_lm = np.array([index[s[1]] for s in used], dtype=int)
    pb.s_y = np.array([s[2] for s in used]).reshape(-1, 2)
    pb.s_R = np.array([0.5 * (s[3] + s[3].T) for s in used]).reshape(-1, 2, 2)
    pb.s_info = np.array([_information(R) for R in pb.s_R]).reshape(-1, 2, 2)


def _landmark_priors(pb, history, ids, index, landmarks, sightings):
    """``pb.lm_ids``, ``init_lm``, ``lm_prior``, ``lm_prior_info``: a prior-map landmark keeps
    its prior, every other one gets the vague prior at its initial value."""
    M = len(ids)
    pb.lm_ids = ids
    pb.init_lm = np.zeros((M, 2))
    pb.lm_prior = np.zeros((M, 2))
    pb.lm_prior_info = np.tile(np.eye(2) / VAGUE_LANDMARK_SIGMA ** 2, (M, 1, 1))
    have = set()
    for mid, (m, c) in history.prior_landmarks.items():
        j = index[mid]
        pb.lm_prior[j] = m
        pb.lm_prior_info[j] = _information(c)
        pb.init_lm[j] = m
        have.add(mid)
    for mid, val in landmarks.items():
        if int(mid) in index:
            pb.init_lm[index[int(mid)]] = np.asarray(val[0], dtype=float)[:2]
            have.add(int(mid))
    for kk, mid, y, _ in sightings:
        if mid in index and mid not in have:
            pb.init_lm[index[mid]] = _compose(pb.init_pose[kk], [y[0], y[1], 0.0])[:2]
            have.add(mid)
    for mid in ids:
        if mid not in history.prior_landmarks:
            pb.lm_prior[index[mid]] = pb.init_lm[index[mid]]


def _information(cov):
    """Inverse of a covariance, symmetrised, its variances floored at
    :data:`COVARIANCE_JITTER` (a zero σ, which the EKF accepts, is then a very strong prior,
    not a singular one; any usual covariance is inverted as it is)."""
    cov = np.asarray(cov, dtype=float)
    cov = 0.5 * (cov + cov.T)
    d = np.diag(cov)
    return np.linalg.inv(cov + np.diag(np.maximum(COVARIANCE_JITTER - d, 0.0)))
