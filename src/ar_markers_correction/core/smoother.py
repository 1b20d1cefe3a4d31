"""Batch smoothing of a recorded EKF-SLAM run: the whole trajectory given all the data.

The EKF's pose at ``t`` uses the data up to ``t`` only; after a run, or at any moment of it,
every pose can be re-estimated from *all* the sightings — the full-SLAM maximum a posteriori
estimate of the EKF's own problem (:mod:`smoother_problem`). :func:`solve`: Levenberg–Marquardt
with a Huber loss on the sightings (IRLS weights, robust cost for step acceptance), from the
EKF's own estimates, then the χ² gate: drop each sighting whose squared Mahalanobis residual
exceeds the ``gate_probability`` quantile (2 dof), re-solve, until the dropped set is stable.

The normal equations have the arrow structure of SLAM: the pose block ``A`` block tridiagonal
(:mod:`block_tridiagonal`), the landmark block ``D`` block diagonal, ``B`` coupling them; the
poses are eliminated and the landmarks solved from the Schur complement ``S = D - Bᵀ A⁻¹ B``;
the marginal covariances come from the same factorisation. Between two keys the smoothed
trajectory is the smoothed key pose ⊕ the odometry since (:meth:`SmoothedRun.poses_at`).
Why and what it gains: ``docs/decisions.md`` ("Smoothing a run").
"""
from collections import OrderedDict

import numpy as np

from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.filters.gating import chi2_threshold
from ar_markers_correction.core.block_tridiagonal import BlockTridiagonal
from ar_markers_correction.core.smoother_factors import (HUBER_K, huber_cost, huber_weights,
                                                         odometry_residuals, quadratic_form,
                                                         sighting_residuals)
from ar_markers_correction.core.transforms import se2_compose as _compose, se2_compose_jacobians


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
        cost += 0.5 * float(np.sum(quadratic_form(e, W)))
    # landmark priors
    if M:
        el = lm - pb.lm_prior
        D += pb.lm_prior_info
        gl += np.einsum('nij,nj->ni', pb.lm_prior_info, el)
        cost += 0.5 * float(np.sum(quadratic_form(el, pb.lm_prior_info)))
    # sightings (Huber, IRLS)
    idx = np.flatnonzero(kept)
    if len(idx):
        k, j = pb.s_key[idx], pb.s_lm[idx]
        e, Jx, Jl = sighting_residuals(x[k], lm[j], pb.s_y[idx])
        d = np.sqrt(np.maximum(quadratic_form(e, pb.s_info[idx]), 0.0))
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
        cost += 0.5 * float(np.sum(quadratic_form(e, pb.inc_info)))
    if len(lm):
        cost += 0.5 * float(np.sum(quadratic_form(lm - pb.lm_prior, pb.lm_prior_info)))
    idx = np.flatnonzero(kept)
    if len(idx):
        e, _, _ = sighting_residuals(x[pb.s_key[idx]], lm[pb.s_lm[idx]], pb.s_y[idx])
        cost += huber_cost(np.sqrt(np.maximum(quadratic_form(e, pb.s_info[idx]), 0.0)), huber_k)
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
            d2 = quadratic_form(e, pb.s_info)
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
