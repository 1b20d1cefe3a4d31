"""Batch smoothing of a recorded EKF-SLAM run: the whole trajectory given all the data.

The EKF's pose at time ``t`` uses the data up to ``t`` only (it must: a robot drives on it).
After a run, or at any moment of it, every pose can be re-estimated from *all* the
sightings, the later ones too — the full-SLAM maximum a posteriori estimate. On the MRCLAM
data (``bench/mrclam``) that halves the filter's trajectory error: the filter's error is
largest in stretches without landmarks, where it can only extrapolate, while the smoother
sees both ends of the stretch. A causal estimator cannot do this (the README's MRCLAM
section measures the gap), so the package offers both: the EKF online, this smoother for
the trajectory and the map of a finished (or running) session.

The problem, term for term the EKF's own (the same models, nothing re-tuned)
----------------------------------------------------------------------------
:class:`RunHistory`, filled by :class:`ekf_pipeline.EkfSlamPipeline` when it is created with
``history=True``, records what the filter consumed: every integrated odometry piece
``(start, end, filtered twist)`` and every marker frame it applied ``(stamp, sightings in
base_link with the R the filter used, the filter's pose after the update)``, plus the
initial pose prior and a prior map. :func:`build_problem` turns it into

* key poses at the start, at every frame and at least every ``key_spacing`` seconds (at
  odometry stamps: a longer single odometry piece is not split);
* between consecutive keys, the odometry pieces integrated by the pipeline's own integrator
  (so the increment and its covariance are exactly what the EKF predicted with), as the
  factor ``e = (⊖x_k ⊕ x_{k+1}) - Δ``, information ``P_Δ⁻¹``;
* every sighting (accepted by the filter or not: this solver gates on its own), the EKF's
  measurement model ``e = Rot(ψ_k)ᵀ (l_j - p_k) - y``, information ``R⁻¹``;
* a frame stamped before the first odometry (applied by the EKF at the initial pose) at the
  first key;
* a prior on the first pose (the EKF's ``P0``) and on each landmark of a prior map; every
  other landmark a vague 1 km prior (keeps a landmark whose sightings are all gated out
  determined; its pull is 10⁻⁶ of one sighting's).

:func:`solve`: Levenberg–Marquardt with a Huber loss on the sightings (IRLS weights, robust
cost for step acceptance), from the EKF's own estimates (its filtered pose at each key and
its final map: no wrong minimum to fall into from there, unlike dead reckoning), then the
χ² gate: drop each sighting whose Gaussian squared Mahalanobis residual exceeds the
``gate_probability`` quantile (2 dof), re-solve, until the dropped set is stable — the
dataset README's recipe for the "gated batch smoother" the bench compares against.

The EKF's lost-robot inflations (a decision, measured)
-----------------------------------------------------
Where the EKF inflated the robot's covariance (``lost_robot_inflation``: every sighting of a
frame failed its gate), the history records what it added. ``build_problem(...,
inflations=True)`` adds it to the odometry factor into that frame (extra process noise where
the filter judged itself lost). It is off by default: the inflation repairs the *filter's*
overconfidence after a long stretch without landmarks, not bad odometry, and the smoother,
which sees the sightings after the stretch too, does not need it. Measured on MRCLAM
(``bench/mrclam``, aligned ATE, robots with inflations): robot 3 0.066 m without, 0.073 m
with; robot 5 0.092 m / 0.096 m; robots 2 and 4 within 1 mm.

The linear algebra (numpy only)
-------------------------------
The normal equations have the arrow structure of SLAM: the pose block ``A`` is block
tridiagonal (each odometry factor couples consecutive keys), the landmark block ``D`` block
diagonal, ``B`` couples poses and landmarks. The landmarks are few (tens) and the poses many
(thousands), so the poses are eliminated by a block Thomas recursion (``A⁻¹[g, B]`` in
``O(K · M)``) and the landmarks solved from the Schur complement ``S = D - Bᵀ A⁻¹ B``
(``2M × 2M``). The marginal covariances come from the same factorisation: the diagonal
blocks of ``A⁻¹`` by the backward recursion ``Σ_k = C_k⁻¹ + G_k Σ_{k+1} G_kᵀ`` plus the
landmarks' share ``X_k S⁻¹ X_kᵀ``. Tests compare all of it with a dense solve.

Between two keys the smoothed trajectory is the smoothed key pose ⊕ the odometry since
(:meth:`SmoothedRun.poses_at`), with the key's covariance carried forward like the EKF's
``pose()``.
"""
import math
from collections import OrderedDict

import numpy as np

from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.filters.gating import chi2_threshold
from ar_markers_correction.core.transforms import se2_compose as _compose, se2_compose_jacobians

HUBER_K = 1.345           # Huber threshold on the whitened residual norm (95 % efficiency)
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


# ------------------------------------------------------------------ residuals, Jacobians
def odometry_residuals(xa, xb, inc):
    """``e = (⊖x_a ⊕ x_b) - Δ`` (yaw wrapped) and its Jacobians w.r.t. ``x_a``, ``x_b``.

    Vectorised over rows: ``xa``, ``xb``, ``inc`` (n, 3) → ``e`` (n, 3), ``Ja``, ``Jb``
    (n, 3, 3).
    """
    c, s = np.cos(xa[:, 2]), np.sin(xa[:, 2])
    dx, dy = xb[:, 0] - xa[:, 0], xb[:, 1] - xa[:, 1]
    e = np.stack([c * dx + s * dy - inc[:, 0], -s * dx + c * dy - inc[:, 1],
                  wrap_angle(xb[:, 2] - xa[:, 2] - inc[:, 2])], axis=1)
    n = len(xa)
    Ja = np.zeros((n, 3, 3))
    Jb = np.zeros((n, 3, 3))
    Ja[:, 0, 0], Ja[:, 0, 1], Ja[:, 0, 2] = -c, -s, -s * dx + c * dy
    Ja[:, 1, 0], Ja[:, 1, 1], Ja[:, 1, 2] = s, -c, -c * dx - s * dy
    Ja[:, 2, 2] = -1.0
    Jb[:, 0, 0], Jb[:, 0, 1] = c, s
    Jb[:, 1, 0], Jb[:, 1, 1] = -s, c
    Jb[:, 2, 2] = 1.0
    return e, Ja, Jb


def sighting_residuals(x, lm, y):
    """``e = Rot(ψ)ᵀ (l - p) - y`` (the EKF's ``h``) and its Jacobians w.r.t. the pose
    (n, 2, 3) and the landmark (n, 2, 2); rows vectorised."""
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    dx, dy = lm[:, 0] - x[:, 0], lm[:, 1] - x[:, 1]
    e = np.stack([c * dx + s * dy - y[:, 0], -s * dx + c * dy - y[:, 1]], axis=1)
    n = len(x)
    Jx = np.zeros((n, 2, 3))
    Jl = np.zeros((n, 2, 2))
    Jx[:, 0, 0], Jx[:, 0, 1], Jx[:, 0, 2] = -c, -s, -s * dx + c * dy
    Jx[:, 1, 0], Jx[:, 1, 1], Jx[:, 1, 2] = s, -c, -c * dx - s * dy
    Jl[:, 0, 0], Jl[:, 0, 1] = c, s
    Jl[:, 1, 0], Jl[:, 1, 1] = -s, c
    return e, Jx, Jl


def _quad(e, info):
    return np.einsum('ni,nij,nj->n', e, info, e)


def huber_weights(d, k=HUBER_K):
    """IRLS weights of the whitened residual norms ``d``: 1 inside ``k``, ``k/d`` outside."""
    d = np.asarray(d, dtype=float)
    return np.where(d <= k, 1.0, k / np.maximum(d, 1e-300))


def huber_cost(d, k=HUBER_K):
    """Σ ρ(d): ``d²/2`` inside ``k``, ``k d - k²/2`` outside."""
    d = np.asarray(d, dtype=float)
    return float(np.sum(np.where(d <= k, 0.5 * d * d, k * d - 0.5 * k * k)))


# ------------------------------------------------------------ block tridiagonal solver
class BlockTridiagonal(object):
    """Factorisation of a symmetric positive-definite block-tridiagonal matrix.

    ``diag`` (K, b, b) the diagonal blocks, ``upper`` (K-1, b, b) the blocks ``(k, k+1)``.
    Block Thomas (LDLᵀ): ``C_0 = A_00``, ``C_k = A_kk - A_{k-1,k}ᵀ C_{k-1}⁻¹ A_{k-1,k}``.
    """

    def __init__(self, diag, upper):
        K = len(diag)
        self.upper = upper
        self.Cinv = np.zeros_like(diag)
        C = diag[0]
        for k in range(K):
            if k > 0:
                G = self.Cinv[k - 1].dot(upper[k - 1])        # C_{k-1}⁻¹ E_{k-1}
                C = diag[k] - upper[k - 1].T.dot(G)
            ci = np.linalg.inv(C)
            self.Cinv[k] = 0.5 * (ci + ci.T)

    def solve(self, Y):
        """``A⁻¹ Y`` for ``Y`` (K, b, r)."""
        K = len(self.Cinv)
        Z = np.array(Y, dtype=float, copy=True)
        for k in range(1, K):   # forward: Y'_k = Y_k - E_{k-1}ᵀ C_{k-1}⁻¹ Y'_{k-1}
            Z[k] -= self.upper[k - 1].T.dot(self.Cinv[k - 1].dot(Z[k - 1]))
        Z[K - 1] = self.Cinv[K - 1].dot(Z[K - 1])
        for k in range(K - 2, -1, -1):
            Z[k] = self.Cinv[k].dot(Z[k] - self.upper[k].dot(Z[k + 1]))
        return Z

    def inverse_diagonal(self):
        """The diagonal blocks of ``A⁻¹`` (K, b, b)."""
        K = len(self.Cinv)
        S = np.zeros_like(self.Cinv)
        S[K - 1] = self.Cinv[K - 1]
        for k in range(K - 2, -1, -1):
            G = self.Cinv[k].dot(self.upper[k])
            S[k] = self.Cinv[k] + G.dot(S[k + 1]).dot(G.T)
        return S


# ----------------------------------------------------------------------------- solver
def normal_equations(pb, x, lm, kept, huber_k=HUBER_K):
    """Gauss–Newton system at ``(x, lm)``: ``(A_diag, A_upper, B, D, g_pose, g_lm, cost)``.

    ``B`` is (K, M, 3, 2) (block ``(k, j)``), ``D`` (M, 2, 2); the cost is ½ Σ of the
    Gaussian terms plus the Huber cost of the kept sightings.
    """
    K, M = len(x), len(lm)
    Ad = np.zeros((K, 3, 3))
    Au = np.zeros((max(K - 1, 0), 3, 3))
    B = np.zeros((K, M, 3, 2))
    D = np.zeros((M, 2, 2))
    gp = np.zeros((K, 3))
    gl = np.zeros((M, 2))
    # prior on the first pose
    e0 = x[0] - pb.prior_pose
    e0[2] = wrap_angle(e0[2])
    Ad[0] += pb.prior_info
    gp[0] += pb.prior_info.dot(e0)
    cost = 0.5 * float(e0.dot(pb.prior_info).dot(e0))
    # odometry
    if K > 1:
        e, Ja, Jb = odometry_residuals(x[:-1], x[1:], pb.inc)
        W = pb.inc_info
        WJa = np.einsum('nij,njk->nik', W, Ja)
        WJb = np.einsum('nij,njk->nik', W, Jb)
        Ad[:-1] += np.einsum('nji,njk->nik', Ja, WJa)
        Ad[1:] += np.einsum('nji,njk->nik', Jb, WJb)
        Au[:] = np.einsum('nji,njk->nik', Ja, WJb)
        We = np.einsum('nij,nj->ni', W, e)
        gp[:-1] += np.einsum('nji,nj->ni', Ja, We)
        gp[1:] += np.einsum('nji,nj->ni', Jb, We)
        cost += 0.5 * float(np.sum(_quad(e, W)))
    # landmark priors
    if M:
        el = lm - pb.lm_prior
        D += pb.lm_prior_info
        gl += np.einsum('nij,nj->ni', pb.lm_prior_info, el)
        cost += 0.5 * float(np.sum(_quad(el, pb.lm_prior_info)))
    # sightings (Huber, IRLS)
    idx = np.flatnonzero(kept)
    if len(idx):
        k, j = pb.s_key[idx], pb.s_lm[idx]
        e, Jx, Jl = sighting_residuals(x[k], lm[j], pb.s_y[idx])
        d = np.sqrt(np.maximum(_quad(e, pb.s_info[idx]), 0.0))
        w = huber_weights(d, huber_k)
        W = pb.s_info[idx] * w[:, None, None]
        WJx = np.einsum('nij,njk->nik', W, Jx)
        WJl = np.einsum('nij,njk->nik', W, Jl)
        np.add.at(Ad, k, np.einsum('nji,njk->nik', Jx, WJx))
        np.add.at(B, (k, j), np.einsum('nji,njk->nik', Jx, WJl))
        np.add.at(D, j, np.einsum('nji,njk->nik', Jl, WJl))
        We = np.einsum('nij,nj->ni', W, e)
        np.add.at(gp, k, np.einsum('nji,nj->ni', Jx, We))
        np.add.at(gl, j, np.einsum('nji,nj->ni', Jl, We))
        cost += huber_cost(d, huber_k)
    return Ad, Au, B, D, gp, gl, cost


def total_cost(pb, x, lm, kept, huber_k=HUBER_K):
    """The robust cost at ``(x, lm)`` (what :func:`normal_equations` reports), cheaply."""
    e0 = x[0] - pb.prior_pose
    e0[2] = wrap_angle(e0[2])
    cost = 0.5 * float(e0.dot(pb.prior_info).dot(e0))
    if len(x) > 1:
        e, _, _ = odometry_residuals(x[:-1], x[1:], pb.inc)
        cost += 0.5 * float(np.sum(_quad(e, pb.inc_info)))
    if len(lm):
        cost += 0.5 * float(np.sum(_quad(lm - pb.lm_prior, pb.lm_prior_info)))
    idx = np.flatnonzero(kept)
    if len(idx):
        e, _, _ = sighting_residuals(x[pb.s_key[idx]], lm[pb.s_lm[idx]], pb.s_y[idx])
        cost += huber_cost(np.sqrt(np.maximum(_quad(e, pb.s_info[idx]), 0.0)), huber_k)
    return cost


def solve_linear(Ad, Au, B, D, gp, gl, damping=0.0):
    """Solve ``(H + λ diag H) δ = -g`` by the Schur complement on the landmarks.

    Returns ``(δ_pose (K, 3), δ_lm (M, 2), factor, X, Sinv)`` (``X = A⁻¹B``,
    ``Sinv = S⁻¹``, kept for the marginals).
    """
    K, M = len(Ad), len(D)
    if damping:
        Ad = Ad + damping * np.einsum('nii->ni', Ad)[:, :, None] * np.eye(3)
        D = D + damping * np.einsum('nii->ni', D)[:, :, None] * np.eye(2)
    fac = BlockTridiagonal(Ad, Au)
    rhs = np.concatenate([gp[:, :, None], B.transpose(0, 2, 1, 3).reshape(K, 3, 2 * M)],
                         axis=2)
    Z = fac.solve(rhs)
    yp = Z[:, :, 0]
    X = Z[:, :, 1:]                                    # (K, 3, 2M)
    if M == 0:
        return -yp, np.zeros((0, 2)), fac, X, np.zeros((0, 0))
    Bf = B.transpose(0, 2, 1, 3).reshape(K * 3, 2 * M)
    Dd = np.zeros((2 * M, 2 * M))
    for j in range(M):
        Dd[2 * j:2 * j + 2, 2 * j:2 * j + 2] = D[j]
    S = Dd - Bf.T.dot(X.reshape(K * 3, 2 * M))
    S = 0.5 * (S + S.T)
    Sinv = np.linalg.inv(S)
    dl = Sinv.dot(-gl.reshape(-1) + Bf.T.dot(yp.reshape(-1)))
    dp = -yp - np.einsum('kir,r->ki', X, dl)
    return dp, dl.reshape(M, 2), fac, X, 0.5 * (Sinv + Sinv.T)


def _levenberg_marquardt(pb, x, lm, kept, huber_k, max_iterations, tol):
    lam = 1e-4
    cost = total_cost(pb, x, lm, kept, huber_k)
    iterations = 0
    for _ in range(max_iterations):
        Ad, Au, B, D, gp, gl, cost = normal_equations(pb, x, lm, kept, huber_k)
        improved = False
        while lam < 1e8:
            dp, dl, _, _, _ = solve_linear(Ad, Au, B, D, gp, gl, lam)
            xn = x + dp
            xn[:, 2] = wrap_angle(xn[:, 2])
            ln = lm + dl
            cn = total_cost(pb, xn, ln, kept, huber_k)
            if np.isfinite(cn) and cn <= cost:
                improved = True
                break
            lam *= 10.0
        iterations += 1
        if not improved:
            break
        rel = (cost - cn) / max(cost, 1e-300)
        x, lm = xn, ln
        lam = max(lam / 10.0, 1e-9)
        step = max(np.max(np.abs(dp)) if dp.size else 0.0,
                   np.max(np.abs(dl)) if dl.size else 0.0)
        cost = cn
        if rel < tol or step < 1e-10:
            break
    return x, lm, cost, iterations


def solve(pb, gate_probability=0.99, huber_k=HUBER_K, max_iterations=100, tol=1e-10,
          max_rounds=20):
    """Smooth :class:`Problem` ``pb``: LM with Huber, then the χ² gate loop.

    Returns
    -------
    dict
        ``key_pose`` (K, 3), ``key_cov`` (K, 3, 3) marginals, ``lm`` (M, 2), ``lm_cov``
        (M, 2, 2), ``kept`` (n,) the sightings the solution used (those inside the gate, but
        when ``stats['gate_converged']`` is False: the rounds ran out), ``d2`` (n,) their squared
        Mahalanobis residuals, ``stats`` (rounds, iterations, dropped, cost).
    """
    gate = chi2_threshold(float(gate_probability), 2)
    x, lm = pb.init_pose.copy(), pb.init_lm.copy()
    n = len(pb.s_key)
    kept = np.ones(n, dtype=bool)
    rounds = []
    converged = False
    for rnd in range(int(max_rounds) + 1):
        x, lm, cost, its = _levenberg_marquardt(pb, x, lm, kept, huber_k, max_iterations, tol)
        if n:
            e, _, _ = sighting_residuals(x[pb.s_key], lm[pb.s_lm], pb.s_y)
            d2 = _quad(e, pb.s_info)
        else:
            d2 = np.zeros(0)
        new = d2 <= gate
        rounds.append({'iterations': its, 'cost': cost, 'dropped': int(np.sum(~new)),
                       'changed': int(np.sum(new != kept))})
        if np.array_equal(new, kept) and rnd > 0:
            converged = True
            break
        if rnd == int(max_rounds):
            break     # out of rounds: keep the set the solution was computed with
        kept = new
    # marginals at the solution (the kept set, its Huber weights)
    Ad, Au, B, D, gp, gl, cost = normal_equations(pb, x, lm, kept, huber_k)
    _, _, fac, X, Sinv = solve_linear(Ad, Au, B, D, gp, gl, 0.0)
    key_cov = fac.inverse_diagonal()
    M = len(lm)
    lm_cov = np.zeros((M, 2, 2))
    if M:
        key_cov = key_cov + np.einsum('kir,rs,kjs->kij', X, Sinv, X)
        for j in range(M):
            lm_cov[j] = Sinv[2 * j:2 * j + 2, 2 * j:2 * j + 2]
    key_cov = 0.5 * (key_cov + np.transpose(key_cov, (0, 2, 1)))
    return {'key_pose': x, 'key_cov': key_cov, 'lm': lm, 'lm_cov': lm_cov, 'kept': kept,
            'd2': d2, 'stats': {'keys': int(len(x)), 'landmarks': int(M), 'sightings': int(n),
                                'dropped': int(np.sum(~kept)), 'rounds': rounds,
                                'gate_converged': converged, 'cost': float(cost)}}


class SmoothedRun(object):
    """The smoothed trajectory and map of a run.

    Attributes
    ----------
    t, pose, cov : arrays (N,), (N, 3), (N, 3, 3)
        At every odometry piece end (the EKF's pose times): key pose ⊕ the odometry since.
    key_t, key_pose, key_cov : the key poses and their marginals.
    landmarks : OrderedDict id → (mean (2,), cov (2, 2)).
    observations : dict id → number of its sightings inside the gate.
    stats : dict.
    """

    def __init__(self, pb, sol):
        self.key_t = pb.key_t
        self.key_pose = sol['key_pose']
        self.key_cov = sol['key_cov']
        self.landmarks = OrderedDict((int(i), (sol['lm'][j].copy(), sol['lm_cov'][j].copy()))
                                     for j, i in enumerate(pb.lm_ids))
        self.stats = sol['stats']
        self.kept = sol['kept']
        counts = np.bincount(pb.s_lm[self.kept], minlength=len(pb.lm_ids)) if len(
            pb.s_lm) else np.zeros(len(pb.lm_ids), dtype=int)
        self.observations = dict((int(i), int(counts[j])) for j, i in enumerate(pb.lm_ids))
        st, sk, sd, sc = pb.samples
        self.t = st
        pose = np.zeros((len(st), 3))
        cov = np.zeros((len(st), 3, 3))
        for i in range(len(st)):
            base = self.key_pose[sk[i]]
            pose[i] = _compose(base, sd[i])
            ja, jb = se2_compose_jacobians(base, sd[i])
            cv = ja.dot(self.key_cov[sk[i]]).dot(ja.T) + jb.dot(sc[i]).dot(jb.T)
            cov[i] = 0.5 * (cv + cv.T)
        self.pose = pose
        self.cov = cov

    def poses_at(self, times):
        """Smoothed poses (and covariances) at ``times``: the latest sample at or before each
        (the samples are the EKF's pose times, so its own stamps are hit exactly)."""
        times = np.asarray(times, dtype=float)
        # 1 µs tolerance: a stamp through a ROS Time round trip (float64 epoch seconds have
        # a 0.24 µs spacing) still finds its own sample; samples are >= ~10 ms apart
        i = np.clip(np.searchsorted(self.t, times + 1e-6, side='right') - 1, 0, len(self.t) - 1)
        return self.pose[i], self.cov[i]
