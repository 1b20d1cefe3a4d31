"""Tests of smoother.py (the batch smoother of a recorded EKF-SLAM run).

Everything is checked against an independent computation, seeded:

* the residual Jacobians against central finite differences;
* the block-tridiagonal factorisation against a dense solve / inverse;
* the normal equations, the Schur-complement step and the marginals against the dense
  ``JᵀJ`` of a whitened residual vector written here from scratch (loops, Cholesky factors,
  finite differences), on a small hand-built :class:`smoother_problem.Problem`;
* the solution against the optimality condition (a finite-difference gradient) and the
  χ² gate against the same problem without the outlier;
* :func:`smoother_problem.build_problem` against a hand-integrated toy history;
* the pipeline-level smoother against the filter's own dead reckoning, and, on seeded
  simulated runs of the bundled ``gazebo_sim`` world, against the simulator's ground truth.
"""
import math
import os

import numpy as np
import pytest

from ar_markers_correction.datasets import bundled
from ar_markers_correction.sim import simulator
from ar_markers_correction.sim.world import load_world
from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.filters.gating import chi2_threshold
from ar_markers_correction.evaluation.association import interpolate_poses
from ar_markers_correction.evaluation.consistency import nees
from ar_markers_correction.core.pipeline_runner import PipelineRunner, feed, sim_events
from ar_markers_correction.core.history import RunHistory
from ar_markers_correction.core.block_tridiagonal import BlockTridiagonal
from ar_markers_correction.core.smoother import normal_equations, solve, solve_linear, total_cost
from ar_markers_correction.core.smoother_factors import (HUBER_K, odometry_residuals,
                                                         sighting_residuals)
from ar_markers_correction.core.smoother_problem import (INCREMENT_JITTER, VAGUE_LANDMARK_SIGMA,
                                                         Problem, build_problem, key_times)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
H_FD = 1e-6     # central-difference step


# ------------------------------------------------------------------ independent helpers
def wrap(a):
    """Angle(s) to [-pi, pi) (written here, not the package's wrap_angle)."""
    return (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def rot(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


def relative_pose(xa, xb):
    """⊖xa ⊕ xb, one pose."""
    return np.concatenate([rot(xa[2]).T.dot(xb[:2] - xa[:2]), [wrap(xb[2] - xa[2])]])


def compose(a, b):
    return np.concatenate([a[:2] + rot(a[2]).dot(b[:2]), [wrap(a[2] + b[2])]])


def random_spd(rng, n, sigma):
    """A random SPD matrix with standard deviations of the order of ``sigma``."""
    A = rng.randn(n, n)
    return sigma ** 2 * (A.dot(A.T) / n + 0.3 * np.eye(n))


def fd_jacobian_rows(fun, x, wrap_cols=()):
    """Row-wise central differences of ``fun`` (n, d) -> (n, m): (n, m, d); the components
    ``wrap_cols`` of the output are angles (their differences are wrapped)."""
    n, d = x.shape
    cols = []
    for j in range(d):
        dx = np.zeros_like(x)
        dx[:, j] = H_FD
        diff = np.asarray(fun(x + dx)) - np.asarray(fun(x - dx))
        for c in wrap_cols:
            diff[:, c] = wrap(diff[:, c])
        cols.append(diff / (2.0 * H_FD))
    return np.stack(cols, axis=2)


def fd_jacobian(fun, z):
    """Central differences of ``fun`` R^n -> R^m at ``z``: (m, n)."""
    cols = []
    for i in range(len(z)):
        d = np.zeros_like(z)
        d[i] = H_FD
        cols.append((fun(z + d) - fun(z - d)) / (2.0 * H_FD))
    return np.array(cols).T


def random_poses(rng, n):
    """n poses, yaw uniform over the circle, a few of them within 1e-7 of ±pi."""
    x = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    x[:3, 2] = [math.pi - 1e-7, -math.pi + 1e-7, math.pi - 3e-7]
    return x


# ------------------------------------------------------------- 1. residuals, Jacobians
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_odometry_residuals_values_and_jacobians(seed):
    rng = np.random.RandomState(seed)
    n = 30
    xa = random_poses(rng, n)
    xb = np.column_stack([xa[:, :2] + rng.uniform(-1.5, 1.5, (n, 2)),
                          rng.uniform(-math.pi, math.pi, n)])
    inc = np.column_stack([rng.uniform(-1.5, 1.5, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    e, Ja, Jb = odometry_residuals(xa, xb, inc)
    # values: ⊖xa ⊕ xb - Δ with the yaw wrapped (and the wrap is needed on these rows)
    raw_yaw = xb[:, 2] - xa[:, 2] - inc[:, 2]
    assert np.sum(np.abs(raw_yaw) > math.pi) >= 5
    want = np.array([relative_pose(a, b) - d for a, b, d in zip(xa, xb, inc)])
    np.testing.assert_allclose(e[:, :2], want[:, :2], atol=1e-12)
    assert np.all(np.abs(e[:, 2]) <= math.pi + 1e-12)
    np.testing.assert_allclose(wrap(e[:, 2] - raw_yaw), 0.0, atol=1e-12)
    # Jacobians: central differences (angle outputs differenced on the circle)
    Ja_num = fd_jacobian_rows(lambda v: odometry_residuals(v, xb, inc)[0], xa, wrap_cols=(2,))
    Jb_num = fd_jacobian_rows(lambda v: odometry_residuals(xa, v, inc)[0], xb, wrap_cols=(2,))
    np.testing.assert_allclose(Ja, Ja_num, atol=1e-7)
    np.testing.assert_allclose(Jb, Jb_num, atol=1e-7)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_sighting_residuals_values_and_jacobians(seed):
    rng = np.random.RandomState(10 + seed)
    n = 30
    x = random_poses(rng, n)
    lm = x[:, :2] + rng.uniform(-4, 4, (n, 2))
    y = rng.uniform(-3, 3, (n, 2))
    e, Jx, Jl = sighting_residuals(x, lm, y)
    want = np.array([rot(p[2]).T.dot(l - p[:2]) - z for p, l, z in zip(x, lm, y)])
    np.testing.assert_allclose(e, want, atol=1e-12)
    Jx_num = fd_jacobian_rows(lambda v: sighting_residuals(v, lm, y)[0], x)
    Jl_num = fd_jacobian_rows(lambda v: sighting_residuals(x, v, y)[0], lm)
    np.testing.assert_allclose(Jx, Jx_num, atol=1e-7)
    np.testing.assert_allclose(Jl, Jl_num, atol=1e-7)


# --------------------------------------------------------------- 2. BlockTridiagonal
def random_block_tridiagonal(rng, K, b):
    """Random SPD block-tridiagonal matrix: (diag (K, b, b), upper (K-1, b, b), dense)."""
    upper = rng.randn(max(K - 1, 0), b, b)
    diag = rng.randn(K, b, b)
    diag = diag + np.transpose(diag, (0, 2, 1))
    dense = np.zeros((K * b, K * b))
    for k in range(K):
        dense[k * b:(k + 1) * b, k * b:(k + 1) * b] = diag[k]
    for k in range(K - 1):
        dense[k * b:(k + 1) * b, (k + 1) * b:(k + 2) * b] = upper[k]
        dense[(k + 1) * b:(k + 2) * b, k * b:(k + 1) * b] = upper[k].T
    shift = 0.2 - np.linalg.eigvalsh(dense)[0]     # smallest eigenvalue becomes 0.2
    diag = diag + shift * np.eye(b)
    dense = dense + shift * np.eye(K * b)
    return diag, upper, dense


@pytest.mark.parametrize('K,b,seed', [(7, 3, 0), (7, 3, 1), (9, 2, 2), (2, 3, 3), (1, 3, 4)])
def test_block_tridiagonal_solve_and_inverse_diagonal_match_dense(K, b, seed):
    rng = np.random.RandomState(seed)
    diag, upper, dense = random_block_tridiagonal(rng, K, b)
    assert np.linalg.eigvalsh(dense)[0] > 0.1
    fac = BlockTridiagonal(diag, upper)
    Y = rng.randn(K, b, 4)
    Y0 = Y.copy()
    got = fac.solve(Y)
    np.testing.assert_array_equal(Y, Y0)        # the right-hand side is not overwritten
    want = np.linalg.solve(dense, Y.reshape(K * b, 4)).reshape(K, b, 4)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    inv = np.linalg.inv(dense)
    want_d = np.array([inv[k * b:(k + 1) * b, k * b:(k + 1) * b] for k in range(K)])
    np.testing.assert_allclose(fac.inverse_diagonal(), want_d, rtol=1e-9,
                               atol=1e-9 * np.abs(want_d).max())


# ------------------------------------------------ 3. normal equations, step, marginals
def random_problem(rng, K=8, M=3, sigma_s=0.05, noise=0.3):
    """A hand-built Problem with its ground truth.

    The yaw starts near pi (its prior given as 2.9 - 2 pi) and crosses ±pi; landmark 0 has an
    informative prior, the others the vague one. Measurements are drawn at ``noise`` times their σ
    so that every whitened residual stays inside the Huber threshold (weights 1).
    """
    truth = np.zeros((K, 3))
    truth[0] = [rng.uniform(-1, 1), rng.uniform(-1, 1), 2.9]
    for k in range(1, K):
        step = [rng.uniform(0.3, 0.6), 0.1 * rng.randn(), rng.uniform(-0.2, 0.7)]
        truth[k] = compose(truth[k - 1], np.array(step))
    assert np.any(np.abs(np.diff(truth[:, 2])) > math.pi)     # the yaw wraps somewhere
    lms = truth[:, :2].mean(axis=0) + rng.uniform(-2.5, 2.5, (M, 2))
    pb = Problem()
    pb.key_t = np.arange(K, dtype=float)
    pb.inc_info = np.zeros((K - 1, 3, 3))
    pb.inc = np.zeros((K - 1, 3))
    for k in range(K - 1):
        cov = random_spd(rng, 3, 0.03)
        pb.inc_info[k] = np.linalg.inv(cov)
        d = relative_pose(truth[k], truth[k + 1]) + noise * np.linalg.cholesky(cov).dot(
            rng.randn(3))
        d[2] = wrap(d[2])
        pb.inc[k] = d
    cov0 = np.diag([0.02, 0.02, 0.01]) ** 2
    pb.prior_info = np.linalg.inv(cov0)
    pb.prior_pose = truth[0] + noise * np.sqrt(np.diag(cov0)) * rng.randn(3)
    pb.prior_pose[2] -= 2 * math.pi     # unwrapped, as an odometry's own yaw can be (-3.38)
    pb.lm_ids = [16 + j for j in range(M)]
    pb.lm_prior = lms + rng.uniform(-0.5, 0.5, (M, 2))
    pb.lm_prior_info = np.tile(np.eye(2) / VAGUE_LANDMARK_SIGMA ** 2, (M, 1, 1))
    pb.lm_prior_info[0] = np.linalg.inv(random_spd(rng, 2, 0.1))
    pb.lm_prior[0] = lms[0] + noise * np.linalg.cholesky(
        np.linalg.inv(pb.lm_prior_info[0])).dot(rng.randn(2))
    keys, ids = [], []
    for k in range(K):
        for j in range(M):
            if rng.rand() < 0.7 or k < 2:        # every landmark seen at least twice
                keys.append(k)
                ids.append(j)
    n = len(keys)
    pb.s_key = np.array(keys, dtype=int)
    pb.s_lm = np.array(ids, dtype=int)
    pb.s_R = np.array([random_spd(rng, 2, sigma_s) for _ in range(n)])
    pb.s_info = np.linalg.inv(pb.s_R)
    pb.s_y = np.array([rot(truth[k, 2]).T.dot(lms[j] - truth[k, :2])
                       + noise * np.linalg.cholesky(R).dot(rng.randn(2))
                       for k, j, R in zip(keys, ids, pb.s_R)])
    pb.init_pose = truth + np.array([0.02, 0.02, 0.01]) * rng.randn(K, 3)
    pb.init_pose[:, 2] = wrap(pb.init_pose[:, 2])
    pb.init_lm = lms + 0.03 * rng.randn(M, 2)
    pb.samples = (pb.key_t.copy(), np.arange(K), np.zeros((K, 3)), np.zeros((K, 3, 3)))
    return pb, truth, lms


def whitened_residuals(pb, z, kept=None):
    """All factors' whitened residuals (prior, odometry, landmark priors, sightings) of the
    flat variables ``z = [poses (3K), landmarks (2M)]``; Gaussian (no Huber)."""
    K, M = len(pb.init_pose), len(pb.init_lm)
    x = z[:3 * K].reshape(K, 3)
    lm = z[3 * K:].reshape(M, 2)

    def white(info, e):
        return np.linalg.cholesky(info).T.dot(e)      # eᵀ info e = |Lᵀ e|², info = L Lᵀ

    out = []
    e0 = x[0] - pb.prior_pose
    e0[2] = wrap(e0[2])
    out.append(white(pb.prior_info, e0))
    for k in range(K - 1):
        e = relative_pose(x[k], x[k + 1]) - pb.inc[k]
        e[2] = wrap(e[2])
        out.append(white(pb.inc_info[k], e))
    for j in range(M):
        out.append(white(pb.lm_prior_info[j], lm[j] - pb.lm_prior[j]))
    for i in range(len(pb.s_key)):
        if kept is not None and not kept[i]:
            continue
        p = x[pb.s_key[i]]
        e = rot(p[2]).T.dot(lm[pb.s_lm[i]] - p[:2]) - pb.s_y[i]
        out.append(white(pb.s_info[i], e))
    return np.concatenate(out)


def flat(x, lm):
    return np.concatenate([np.asarray(x).reshape(-1), np.asarray(lm).reshape(-1)])


def dense_system(Ad, Au, B, D):
    """The dense H of normal_equations' blocks."""
    K, M = len(Ad), len(D)
    n = 3 * K + 2 * M
    H = np.zeros((n, n))
    for k in range(K):
        H[3 * k:3 * k + 3, 3 * k:3 * k + 3] = Ad[k]
        for j in range(M):
            H[3 * k:3 * k + 3, 3 * K + 2 * j:3 * K + 2 * j + 2] = B[k, j]
            H[3 * K + 2 * j:3 * K + 2 * j + 2, 3 * k:3 * k + 3] = B[k, j].T
    for k in range(K - 1):
        H[3 * k:3 * k + 3, 3 * k + 3:3 * k + 6] = Au[k]
        H[3 * k + 3:3 * k + 6, 3 * k:3 * k + 3] = Au[k].T
    for j in range(M):
        H[3 * K + 2 * j:3 * K + 2 * j + 2, 3 * K + 2 * j:3 * K + 2 * j + 2] = D[j]
    return H


def sighting_d(pb, x, lm):
    """Whitened sighting residual norms (independent loop)."""
    return np.array([math.sqrt(e.dot(info).dot(e)) for e, info in zip(
        [rot(x[k, 2]).T.dot(lm[j] - x[k, :2]) - y for k, j, y in zip(pb.s_key, pb.s_lm, pb.s_y)],
        pb.s_info)])


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_normal_equations_and_step_match_dense_finite_difference_system(seed):
    rng = np.random.RandomState(seed)
    pb, truth, lms = random_problem(rng)
    K, M = len(truth), len(lms)
    assert len(pb.s_key) >= 12
    # evaluate near (not at) the truth, every sighting inside the Huber threshold
    x = truth + np.array([0.003, 0.003, 0.001]) * rng.randn(K, 3)
    x[:, 2] = wrap(x[:, 2])
    lm = lms + 0.003 * rng.randn(M, 2)
    assert np.max(sighting_d(pb, x, lm)) < HUBER_K
    kept = np.ones(len(pb.s_key), dtype=bool)
    z = flat(x, lm)
    r = whitened_residuals(pb, z)
    J = fd_jacobian(lambda v: whitened_residuals(pb, v), z)
    H, g = J.T.dot(J), J.T.dot(r)
    Ad, Au, B, D, gp, gl, cost = normal_equations(pb, x, lm, kept)
    np.testing.assert_allclose(cost, 0.5 * r.dot(r), rtol=1e-12)
    np.testing.assert_allclose(total_cost(pb, x, lm, kept), 0.5 * r.dot(r), rtol=1e-12)
    scale = np.abs(H).max()
    np.testing.assert_allclose(dense_system(Ad, Au, B, D), H, rtol=1e-6, atol=1e-7 * scale)
    np.testing.assert_allclose(flat(gp, gl), g, rtol=1e-6, atol=1e-7 * np.abs(g).max())
    # the Gauss-Newton step (damping 0) and a damped one: (H + λ diag H) δ = -g
    for lam in (0.0, 0.3):
        dp, dl, _, _, _ = solve_linear(Ad, Au, B, D, gp, gl, lam)
        Hl = H + lam * np.diag(np.diag(H))
        want = -np.linalg.solve(Hl, g)
        np.testing.assert_allclose(flat(dp, dl), want, rtol=1e-6,
                                   atol=1e-7 * np.abs(want).max())


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_solve_marginals_are_the_blocks_of_the_dense_inverse(seed):
    rng = np.random.RandomState(seed)
    pb, truth, lms = random_problem(rng)
    K, M = len(truth), len(lms)
    sol = solve(pb)
    assert sol['kept'].all()
    x, lm = sol['key_pose'], sol['lm']
    assert np.max(sighting_d(pb, x, lm)) < HUBER_K    # Huber weights 1 at the solution
    np.testing.assert_allclose(sol['d2'], sighting_d(pb, x, lm) ** 2, rtol=1e-10)
    z = flat(x, lm)
    J = fd_jacobian(lambda v: whitened_residuals(pb, v), z)
    r = whitened_residuals(pb, z)
    # a minimum: the gradient Jᵀr vanishes (relative to the residual's own size)
    assert np.abs(J.T.dot(r)).max() < 1e-6 * np.abs(J).max() * max(np.abs(r).max(), 1.0)
    cov = np.linalg.inv(J.T.dot(J))
    want_key = np.array([cov[3 * k:3 * k + 3, 3 * k:3 * k + 3] for k in range(K)])
    want_lm = np.array([cov[3 * K + 2 * j:3 * K + 2 * j + 2, 3 * K + 2 * j:3 * K + 2 * j + 2]
                        for j in range(M)])
    np.testing.assert_allclose(sol['key_cov'], want_key, rtol=1e-6,
                               atol=1e-6 * np.abs(want_key).max())
    np.testing.assert_allclose(sol['lm_cov'], want_lm, rtol=1e-6,
                               atol=1e-6 * np.abs(want_lm).max())
    # the landmarks' share matters here: the conditional (pose-block-only) covariance differs
    Hpp_inv_diag = np.array([np.linalg.inv(J[:, :3 * K].T.dot(J[:, :3 * K]))
                             [3 * k:3 * k + 3, 3 * k:3 * k + 3] for k in range(K)])
    assert np.abs(Hpp_inv_diag - want_key).max() > 0.05 * np.abs(want_key).max()
    np.testing.assert_allclose(sol['stats']['cost'], 0.5 * r.dot(r), rtol=1e-10)


# ------------------------------------------------------------ 4. optimality, the gate
def fd_gradient(fun, z):
    g = np.zeros_like(z)
    for i in range(len(z)):
        d = np.zeros_like(z)
        d[i] = H_FD
        g[i] = (fun(z + d) - fun(z - d)) / (2.0 * H_FD)
    return g


def split(pb, z):
    K = len(pb.init_pose)
    return z[:3 * K].reshape(K, 3), z[3 * K:].reshape(-1, 2)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_solution_is_stationary_with_an_active_huber_sighting(seed):
    """One sighting 4σ off (inside a very wide gate, outside the Huber threshold): the
    robust cost's finite-difference gradient vanishes at the solution."""
    rng = np.random.RandomState(20 + seed)
    pb, truth, lms = random_problem(rng)
    bad = len(pb.s_key) // 2
    pb.s_y[bad] = pb.s_y[bad] + 4.0 * np.linalg.cholesky(pb.s_R[bad]).dot([0.6, 0.8])
    sol = solve(pb, gate_probability=1.0 - 1e-12)     # gate 55.3: the outlier stays
    kept = sol['kept']
    assert kept.all()
    x, lm = sol['key_pose'], sol['lm']
    d = sighting_d(pb, x, lm)
    assert d[bad] > 2 * HUBER_K and np.max(np.delete(d, bad)) < HUBER_K

    def cost(z):
        xx, ll = split(pb, z)
        return total_cost(pb, xx, ll, kept)

    g0 = fd_gradient(cost, flat(pb.init_pose, pb.init_lm))
    g1 = fd_gradient(cost, flat(x, lm))
    assert np.abs(g1).max() < 1e-6 * np.abs(g0).max(), (np.abs(g1).max(), np.abs(g0).max())
    # the solution is the robust minimum, not the Gaussian one: the outlier is down-weighted
    gauss = solve(pb, gate_probability=1.0 - 1e-12, huber_k=1e9)
    assert sighting_d(pb, gauss['key_pose'], gauss['lm'])[bad] < d[bad]


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_gross_outlier_is_gated_and_the_rest_is_the_clean_solution(seed):
    rng = np.random.RandomState(30 + seed)
    pb, truth, lms = random_problem(rng)
    n = len(pb.s_key)
    bad = n // 3
    clean = Problem()
    clean.__dict__.update(pb.__dict__)
    keep = np.arange(n) != bad
    for name in ('s_key', 's_lm', 's_y', 's_R', 's_info'):
        setattr(clean, name, getattr(pb, name)[keep].copy())
    pb.s_y = pb.s_y.copy()
    pb.s_y[bad] = pb.s_y[bad] + [2.0, -2.2]        # 3 m off
    sol = solve(pb)
    want = np.ones(n, dtype=bool)
    want[bad] = False
    np.testing.assert_array_equal(sol['kept'], want)
    assert sol['stats']['dropped'] == 1
    assert sol['d2'][bad] > chi2_threshold(0.99, 2)
    ref = solve(clean)
    assert ref['kept'].all()
    # with the outlier gated, the problem is the clean one: same estimate and marginals
    np.testing.assert_allclose(sol['key_pose'], ref['key_pose'], atol=1e-8)
    np.testing.assert_allclose(sol['lm'], ref['lm'], atol=1e-8)
    np.testing.assert_allclose(sol['key_cov'], ref['key_cov'], rtol=1e-6,
                               atol=1e-9 * np.abs(ref['key_cov']).max())
    np.testing.assert_allclose(sol['d2'][keep], ref['d2'], rtol=1e-6, atol=1e-10)
    # and it is close to the truth (the outlier did not drag it)
    assert np.abs(sol['lm'] - lms).max() < 0.1


def pinned_problem(d2_wanted):
    """Poses and landmarks pinned by priors 10⁴ times stronger (in σ) than the sightings, so
    that each sighting's squared Mahalanobis residual at the solution is the one it is built
    with, kept or not: sighting i of landmark i at key 1 with ``d2 = d2_wanted[i]``."""
    rng = np.random.RandomState(7)
    n = len(d2_wanted)
    pb = Problem()
    pb.key_t = np.array([0.0, 1.0])
    truth = np.array([[0.5, -0.3, 3.1], [0.9, -0.2, -3.0]])
    pb.init_pose = truth.copy()
    pb.prior_pose = truth[0].copy()
    pb.prior_info = np.eye(3) / 1e-5 ** 2
    pb.inc = relative_pose(truth[0], truth[1])[None, :]
    pb.inc_info = (np.eye(3) / 1e-5 ** 2)[None]
    lms = truth[1, :2] + rng.uniform(-2, 2, (n, 2))
    pb.lm_ids = list(range(n))
    pb.init_lm = lms.copy()
    pb.lm_prior = lms.copy()
    pb.lm_prior_info = np.tile(np.eye(2) / 1e-5 ** 2, (n, 1, 1))
    pb.s_key = np.ones(n, dtype=int)
    pb.s_lm = np.arange(n)
    pb.s_R = np.array([random_spd(rng, 2, 0.05) for _ in range(n)])
    pb.s_info = np.linalg.inv(pb.s_R)
    pb.s_y = np.zeros((n, 2))
    for i in range(n):
        u = rng.randn(2)
        u /= np.linalg.norm(u)
        pb.s_y[i] = (rot(truth[1, 2]).T.dot(lms[i] - truth[1, :2])
                     + math.sqrt(d2_wanted[i]) * np.linalg.cholesky(pb.s_R[i]).dot(u))
    pb.samples = (pb.key_t.copy(), np.arange(2), np.zeros((2, 3)), np.zeros((2, 3, 3)))
    return pb


def test_gate_is_the_2_dof_chi2_quantile_of_the_mahalanobis_residual():
    # 2 dof: the gate of probability p is -2 ln(1 - p) (9.21 at 0.99; 3 dof would be 11.34)
    d2 = np.array([1.0, 8.9, 9.5, 10.2, 11.0, 30.0])
    pb = pinned_problem(d2)
    for p, want in ((0.99, [1, 1, 0, 0, 0, 0]), (0.995, [1, 1, 1, 1, 0, 0]),
                    (0.9, [1, 0, 0, 0, 0, 0])):
        gate = -2.0 * math.log(1.0 - p)
        assert np.all(np.abs(d2 - gate) > 0.2)
        sol = solve(pb, gate_probability=p)
        np.testing.assert_allclose(sol['d2'], d2, rtol=1e-4)
        np.testing.assert_array_equal(sol['kept'], np.array(want, dtype=bool))
        np.testing.assert_array_equal(sol['kept'], d2 <= gate)
        assert sol['stats']['dropped'] == len(d2) - sum(want)


# ----------------------------------------------------------------------- 6. key_times
@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_key_times_cover_frames_and_respect_the_spacing(seed):
    rng = np.random.RandomState(40 + seed)
    t0 = rng.uniform(0, 100)
    t_end = t0 + rng.uniform(5, 30)
    frames = np.concatenate([t0 + np.sort(rng.uniform(0, t_end - t0, 25)),
                             [t0, t_end, t0 - 1.0, t_end + 2.0]])       # outside: ignored
    frames = np.concatenate([frames, frames[:3]])                        # duplicates
    # clusters (gaps far below the spacing) and one long gap without frames
    frames = frames[(frames < t0 + 2.0) | (frames > t0 + 5.0)]
    inside = np.unique(frames[(frames > t0) & (frames <= t_end)])
    for spacing in (0.37, 1.0, 3.0):
        keys = key_times(t0, t_end, frames, spacing)
        assert keys[0] == t0 and keys[-1] == t_end
        assert np.all(np.diff(keys) > 0)
        assert np.all(np.diff(keys) <= spacing * (1 + 1e-9))
        assert np.all(np.isin(inside, keys))                # exact: the frames' own stamps
        assert np.all((keys >= t0) & (keys <= t_end))
        # no more keys than needed: ceil(gap / spacing) intervals between the anchors
        anchors = np.unique(np.concatenate([[t0], inside, [t_end]]))
        need = int(np.sum(np.ceil(np.diff(anchors) / spacing - 1e-9)))
        assert len(keys) == need + 1
    for spacing in (None, 0.0):
        keys = key_times(t0, t_end, frames, spacing)
        np.testing.assert_array_equal(keys, np.unique(np.concatenate([[t0], inside, [t_end]])))
    # with boundaries (odometry piece ends, here 0.02-0.3 s apart, one 2.5 s piece): fillers
    # only at boundaries, gaps within the spacing except across the long piece
    bnd = np.cumsum(np.concatenate([[t0], rng.uniform(0.02, 0.3, 400)]))
    bnd = bnd[bnd < t_end]
    long_a = bnd[len(bnd) // 2]
    bnd = np.concatenate([bnd[bnd <= long_a], bnd[bnd >= long_a + 2.5]])
    bnd = np.append(bnd[1:], t_end)
    for spacing in (0.37, 1.0, 3.0):
        keys = key_times(t0, t_end, frames, spacing, bnd)
        assert keys[0] == t0 and keys[-1] == t_end and np.all(np.diff(keys) > 0)
        assert np.all(np.isin(inside, keys))
        fillers = np.setdiff1d(keys, np.concatenate([[t0, t_end], inside]))
        assert len(fillers) and np.all(np.isin(fillers, bnd))
        gaps = np.diff(keys)
        over = np.flatnonzero(gaps > spacing * (1 + 1e-9))
        for i in over:   # only where no boundary lies within the spacing
            inner = bnd[(bnd > keys[i]) & (bnd < keys[i + 1])]
            assert len(inner) == 0 or inner[0] - keys[i] > spacing, (spacing, keys[i], inner[:3])


# --------------------------------------------------------- build_problem, toy history
class ToyIntegrator(object):
    """Euler integration of [vx, vy, w] in the start frame; P grows by dt · diag(1, 2, 3)·1e-4."""

    def __init__(self):
        self.x = np.zeros(3)
        self.P = np.zeros((3, 3))

    def get_x(self):
        return self.x.copy()

    def get_P(self):
        return self.P.copy()


def toy_integrate(integ, a, b, v, extra):
    dt = b - a
    c, s = math.cos(integ.x[2]), math.sin(integ.x[2])
    integ.x = integ.x + dt * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
    integ.P = integ.P + dt * np.diag([1.0, 2.0, 3.0]) * 1e-4 * (1.0 if extra is None else extra)


def toy_increment(pieces, ta, tb):
    """The toy integrator over [ta, tb] (pieces clipped), computed independently."""
    integ = ToyIntegrator()
    for a, b, v, extra in pieces:
        lo, hi = max(a, ta), min(b, tb)
        if hi > lo:
            toy_integrate(integ, lo, hi, v, extra)
    return integ.get_x(), integ.get_P()


def test_build_problem_on_a_toy_history():
    rng = np.random.RandomState(5)
    pose0 = np.array([1.0, -0.5, 3.0])
    cov0 = np.diag([1e-3, 2e-3, 5e-4]) ** 2
    prior_lm = {30: (np.array([4.0, 1.0]), np.diag([0.01, 0.02]))}
    h = RunHistory(pose0, cov0, prior_lm)
    stamps = np.cumsum(np.concatenate([[10.0], rng.uniform(0.03, 0.12, 60)]))
    for a, b in zip(stamps[:-1], stamps[1:]):
        h.add_piece(a, b, [0.2 + 0.05 * rng.randn(), 0.01 * rng.randn(), 0.4 * rng.randn()],
                    1.0 + rng.rand())
    # frames inside pieces and one exactly at a piece end; id 7 seen twice, 8 once (dropped:
    # not in the map), 9 once but in the EKF's map, 30 once (prior map)
    f_t = [stamps[5] + 0.01, stamps[20], stamps[33] + 0.02, stamps[50] + 0.005]
    frames = [[(7, [1.0, 0.2], np.eye(2) * 1e-4), (8, [2.0, 0.0], np.eye(2) * 2e-4)],
              [(7, [0.8, 0.1], np.eye(2) * 1e-4), (9, [1.5, -0.3], np.diag([1e-4, 3e-4]))],
              [(30, [0.5, 0.5], np.eye(2) * 1e-4)],
              []]
    filt = [pose0 + [0.1 * i, 0.0, 0.01] for i in range(len(f_t))]
    for t, s, p in zip(f_t, frames, filt):
        h.add_frame(t, s, p)
    h.add_frame(stamps[-1] + 1.0, [(7, [1.0, 0.0], np.eye(2))], pose0)   # after the end
    ekf_map = {9: (np.array([3.0, 3.0]), np.eye(2) * 0.01),
               7: (np.array([2.5, 0.5]), np.eye(2) * 0.01)}
    pb = build_problem(h, ToyIntegrator, toy_integrate, ekf_map, key_spacing=0.5)
    keys = key_times(stamps[0], stamps[-1], f_t, 0.5, stamps[1:])
    np.testing.assert_array_equal(pb.key_t, keys)
    # fillers only at piece ends: no piece is split but at a frame
    fillers = sorted(set(keys) - set(f_t) - {stamps[0], stamps[-1]})
    assert fillers and set(fillers) <= set(stamps[1:])
    K = len(keys)
    for k in range(K - 1):
        d, P = toy_increment(h.pieces, keys[k], keys[k + 1])
        np.testing.assert_allclose(pb.inc[k], d, atol=1e-12)
        np.testing.assert_allclose(np.linalg.inv(pb.inc_info[k]),
                                   P + INCREMENT_JITTER * np.eye(3), rtol=1e-9, atol=1e-15)
    # initial poses: the filtered pose at a frame key, odometry composed in between
    kf = [int(np.flatnonzero(keys == t)[0]) for t in f_t]
    init = [pose0]
    for k in range(1, K):
        init.append(filt[kf.index(k)] if k in kf else compose(init[-1], pb.inc[k - 1]))
    np.testing.assert_allclose(pb.init_pose, np.array(init), atol=1e-12)
    np.testing.assert_allclose(pb.prior_pose, pose0)
    np.testing.assert_allclose(pb.prior_info, np.linalg.inv(cov0), rtol=1e-12)
    # landmarks and sightings
    assert pb.lm_ids == [7, 9, 30]
    np.testing.assert_array_equal(pb.s_key, [kf[0], kf[1], kf[1], kf[2]])
    np.testing.assert_array_equal(pb.s_lm, [0, 0, 1, 2])
    np.testing.assert_allclose(pb.s_y, [[1.0, 0.2], [0.8, 0.1], [1.5, -0.3], [0.5, 0.5]])
    np.testing.assert_allclose(pb.s_info[2], np.diag([1e4, 1e4 / 3.0]), rtol=1e-12)
    np.testing.assert_allclose(pb.init_lm, [[2.5, 0.5], [3.0, 3.0], [4.0, 1.0]])
    np.testing.assert_allclose(pb.lm_prior, pb.init_lm)
    np.testing.assert_allclose(pb.lm_prior_info[2], np.diag([100.0, 50.0]), rtol=1e-12)
    np.testing.assert_allclose(pb.lm_prior_info[0], np.eye(2) / VAGUE_LANDMARK_SIGMA ** 2)
    # without the EKF's map, a landmark starts at its first sighting from its key's pose
    pb2 = build_problem(h, ToyIntegrator, toy_integrate, None, key_spacing=0.5)
    assert pb2.lm_ids == [7, 30]
    np.testing.assert_allclose(pb2.init_lm[0], compose(pb2.init_pose[kf[0]],
                                                       np.array([1.0, 0.2, 0.0]))[:2])
    # samples: every piece end, with the increment since its key
    st, sk, sd, sc = pb.samples
    np.testing.assert_array_equal(st, stamps)
    for t, k, d in zip(st, sk, sd):
        assert keys[k] <= t and (k == K - 1 or t < keys[k + 1])
        np.testing.assert_allclose(d, toy_increment(h.pieces, keys[k], t)[0], atol=1e-12)


def test_build_problem_refuses_an_empty_history_and_smooth_needs_history():
    with pytest.raises(ValueError):
        build_problem(RunHistory(np.zeros(3), np.eye(3)), ToyIntegrator, toy_integrate)
    pipe = EkfSlamPipeline()
    assert not pipe.recorder.enabled and pipe.history_length() == 0
    pipe.on_odom(0.0, [0.1, 0.0, 0.0])
    pipe.on_odom(0.02, [0.1, 0.0, 0.0])
    with pytest.raises(RuntimeError):
        pipe.smooth()
    # with history but before any odometry piece: nothing to smooth
    with pytest.raises(ValueError):
        EkfSlamPipeline(history=True).smooth()


# ---------------------------------------------------------- 5a. odometry only: the EKF
def odometry_only(stamps, seed):
    """The pipeline (history on) fed odometry only; its pose() after each message."""
    rng = np.random.RandomState(seed)
    pipe = EkfSlamPipeline(history=True)
    T, P, C = [], [], []
    for k, t in enumerate(stamps):
        twist = [0.2 + 0.05 * rng.randn(), 0.0, 0.6 * math.sin(0.05 * k) + 0.05 * rng.randn()]
        status = pipe.on_odom(float(t), twist, [0.3, -0.2, 3.0])
        assert status.status in (Status.OK, Status.FIRST)
        p, c = pipe.pose()
        T.append(t)
        P.append(p)
        C.append(c)
    return pipe, np.array(T), np.array(P), np.array(C)


def jittered_stamps(seed, n=601):
    rng = np.random.RandomState(seed)
    return 5.0 + np.cumsum(0.02 + rng.uniform(-0.005, 0.005, n))


def compare_with_dead_reckoning(pipe, T, P, C, key_spacing):
    sm = pipe.smooth(key_spacing=key_spacing)
    assert sm.stats['sightings'] == 0 and len(sm.landmarks) == 0
    sp, sc = sm.poses_at(T)
    assert np.any(np.abs(np.diff(P[:, 2])) > math.pi)       # the yaw crosses ±pi
    err = sp - P
    err[:, 2] = wrap(err[:, 2])
    # covariance: the smoother adds per key the INCREMENT_JITTER (1e-9 I), carried along the
    # lever arm (≤ 2.5 m here): at most 14 keys · 1e-9 · (1 + 2.5²) ≈ 1e-7; measured 1.0e-8
    # (2 keys) and 3.2e-8 (13-14 keys), against |C| up to 1.7e-3 (before fillers started at
    # P = 0 instead of the integrator's P0, as the EKF does between frames: 3.5e-7)
    return sm, np.abs(err).max(), np.abs(sc - C).max()


def test_smoothed_odometry_only_run_is_the_filter_s_dead_reckoning():
    # stamps k / 50 from 0 to 12 s: the 1 s filler keys fall on odometry stamps exactly
    pipe, T, P, C = odometry_only(np.arange(601) / 50.0, 0)
    sm, e_pose, e_cov = compare_with_dead_reckoning(pipe, T, P, C, 1.0)
    assert len(sm.key_t) == 13
    assert e_pose < 1e-9 and e_cov < 1e-7, (e_pose, e_cov)
    # irregular stamps, keys at the start and the end only
    pipe, T, P, C = odometry_only(jittered_stamps(1), 1)
    sm, e_pose, e_cov = compare_with_dead_reckoning(pipe, T, P, C, 0.0)
    assert len(sm.key_t) == 2
    assert e_pose < 1e-9 and e_cov < 1e-7, (e_pose, e_cov)


# Filler keys are taken at odometry stamps (key_times' boundaries), so they never split a
# piece the EKF integrated whole: with jittered stamps (fillers cannot fall on a regular grid)
# the smoothed dead reckoning is still the filter's own. Before the fix (fillers at exact
# 1 s steps, inside pieces) this measured 1.8e-5 m in the pose and 1.2e-5 in the covariance.
def test_filler_keys_inside_odometry_pieces_keep_the_filter_s_dead_reckoning():
    pipe, T, P, C = odometry_only(jittered_stamps(2), 2)
    sm, e_pose, e_cov = compare_with_dead_reckoning(pipe, T, P, C, 1.0)
    assert len(sm.key_t) > 2
    assert e_pose < 1e-9 and e_cov < 1e-7, (e_pose, e_cov)


def test_thesis_integrator_noise_is_reproduced_with_fillers():
    """integrator_noise 'thesis' (Q from the velocity filter's P as it was at each message,
    integrator_P0 0.001 once per frame interval): the smoothed dead reckoning keeps the EKF's
    covariance with 1 s filler keys (each filler restarting at P0 gave 20x the yaw variance
    over 20 s before the fix), and an odometry gap longer than max_dt changes nothing."""
    rng = np.random.RandomState(3)
    stamps = jittered_stamps(4, 1001)
    stamps[500:] += 0.5                        # a gap longer than max_dt (0.1 s)
    pipe = EkfSlamPipeline({'integrator_noise': 'thesis', 'integrator_P0': 0.001},
                           history=True)
    P, C = [], []
    for k, t in enumerate(stamps):
        pipe.on_odom(float(t), [0.2 + 0.05 * rng.randn(), 0.0, 0.6 * math.sin(0.05 * k)],
                     [0.0, 0.0, 0.0])
        p, c = pipe.pose()
        P.append(p)
        C.append(c)
    P, C = np.array(P), np.array(C)
    sm = pipe.smooth(key_spacing=1.0)
    assert len(sm.key_t) > 15
    sp, sc = sm.poses_at(stamps)
    err = sp - P
    err[:, 2] = wrap(err[:, 2])
    assert np.abs(err).max() < 1e-9
    # measured 1.2e-7 (7e-6 of the largest entry: linearisation points, INCREMENT_JITTER);
    # each filler restarting at P0 = 0.001 was off by ~1e-3 per filler
    np.testing.assert_allclose(sc, C, rtol=0, atol=2e-5 * np.abs(C).max())


# ---------------------------------------------- 5b, 5c. seeded runs of a bundled world
WORLD = 'gazebo_sim'
SEEDS = (0, 1, 2)


def simulated_run(k, history):
    run = dict((r['name'], r) for r in bundled.RUNS)[WORLD]
    w = load_world(os.path.join(ROOT, run['world']))
    _, calibration, correction = bundled.variants(run)[0]
    sim = simulator.simulate(w, seed=100 + k, laps=1)
    runner = PipelineRunner(seed=200 + k, correction=correction, accepted_ids=w.accepted_ids,
                            calibration_file=bundled.path(calibration),
                            ekf_params=bundled.ekf_sim_params(), history=history)
    out = {'t': [], 'pose': [], 'cov': [], 'truth': []}
    for t, pose, _ in feed(runner, sim_events(sim)):
        p, c = runner.ekf.pose()
        out['t'].append(t)
        out['pose'].append(p)
        out['cov'].append(c)
        out['truth'].append(pose)
    res = dict((key, np.array(v)) for key, v in out.items())
    res['sim'] = sim
    res['ekf'] = runner.ekf
    res['landmarks'] = runner.ekf.landmarks()
    res['counters'] = dict(runner.ekf.counters())
    return res


@pytest.fixture(scope='module')
def runs():
    out = []
    for k in SEEDS:
        r = simulated_run(k, True)
        r['smoothed'] = r['ekf'].smooth()
        out.append(r)
    return out


def test_history_does_not_change_the_filter(runs):
    plain = simulated_run(SEEDS[0], False)
    rec = runs[0]
    assert plain['ekf'].history_length() == 0 and rec['ekf'].history_length() > 0
    for key in ('t', 'pose', 'cov', 'truth'):
        np.testing.assert_array_equal(plain[key], rec[key])
    assert plain['counters'] == rec['counters']
    assert list(plain['landmarks']) == list(rec['landmarks'])
    for i in plain['landmarks']:
        np.testing.assert_array_equal(plain['landmarks'][i][0], rec['landmarks'][i][0])
        np.testing.assert_array_equal(plain['landmarks'][i][1], rec['landmarks'][i][1])
    np.testing.assert_array_equal(plain['ekf'].slam.get_P(), rec['ekf'].slam.get_P())


def position_rmse(est, truth):
    return float(np.sqrt(np.mean(np.sum((est[:, :2] - truth[:, :2]) ** 2, axis=1))))


def map_rmse(landmarks, sim):
    truth = dict(zip(sim.marker_ids.tolist(), sim.marker_xyz[:, :2]))
    assert sorted(landmarks) == sorted(truth)
    return float(np.sqrt(np.mean([np.sum((m - truth[i]) ** 2) for i, (m, _) in
                                  landmarks.items()])))


def test_smoother_beats_the_filter_on_a_bundled_world(runs):
    """Measured (gazebo_sim, one lap, seeds 100+k / 200+k, k = 0, 1, 2):
    ATE EKF 3.51 / 3.58 / 2.79 cm, smoothed 1.45 / 1.09 / 0.56 cm (mean ratio 0.31);
    map RMSE EKF 1.55 / 1.35 / 0.70 cm, smoothed 1.62 / 1.48 / 0.55 cm. (Over seeds 0-7 the
    smoothed ATE is on average half the EKF's, with one near tie: 1.69 vs 1.67 cm.)"""
    ate_e, ate_s = [], []
    for r in runs:
        sm = r['smoothed']
        assert sm.stats['sightings'] > 500 and sm.stats['keys'] > 500
        np.testing.assert_array_equal(sm.t, r['t'])   # the filter's pose times
        sp, _ = sm.poses_at(r['t'])
        ate_e.append(position_rmse(r['pose'], r['truth']))
        ate_s.append(position_rmse(sp, r['truth']))
        assert ate_s[-1] < ate_e[-1], (ate_s, ate_e)
        # the smoothed map is not worse than the filter's by more than 5 mm
        assert map_rmse(sm.landmarks, r['sim']) < map_rmse(r['landmarks'], r['sim']) + 0.005
    assert np.mean(ate_s) < 0.6 * np.mean(ate_e), (ate_s, ate_e)


def test_smoothed_key_pose_nees_is_sane(runs):
    """Average NEES (3 dof) of the smoothed key poses against the truth interpolated at the
    key stamps. Measured per run (seeds 0, 1, 2): 2.18, 1.18, 0.74, mean 1.37; seeds 0-7
    give 0.74 .. 2.88, mean 1.75 (the EKF's own pose NEES on these runs averages 2.4: both
    are somewhat conservative on this world). The key poses of one run are strongly
    correlated, so its average has few effective degrees of freedom; the band on the mean of
    the three runs, [0.75, 6] (covariance 2x too small .. 4x too large), catches a wrong
    marginal (without the landmarks' share in key_cov these runs give 58, 48, 7.6)."""
    values = []
    for r in runs:
        sm = r['smoothed']
        truth, valid = interpolate_poses(r['sim'].t, r['sim'].pose, sm.key_t)
        assert valid.all()
        err = sm.key_pose - truth
        err[:, 2] = wrap(err[:, 2])
        v = nees(err, sm.key_cov)
        assert np.all(np.isfinite(v))
        values.append(float(np.mean(v)))
    assert 0.75 <= np.mean(values) <= 6.0, values


# ------------------------------------------------- prior map and reset (the node's cases)
def test_smoothing_on_a_prior_map_and_after_a_reset(runs):
    """A second session started on the first one's map (``set_prior_map``): the smoother
    keeps the prior landmarks (their priors hold the map where the first session left it:
    no landmark moves by more than 3 σ of its prior) and beats that session's EKF; a time
    jump back resets the history with the filter (only what follows is smoothed)."""
    first = runs[0]
    prior = first['ekf'].map_entries()
    run = dict((r['name'], r) for r in bundled.RUNS)[WORLD]
    w = load_world(os.path.join(ROOT, run['world']))
    _, calibration, correction = bundled.variants(run)[0]
    sim = simulator.simulate(w, seed=150, laps=1)
    runner = PipelineRunner(seed=250, correction=correction, accepted_ids=w.accepted_ids,
                            calibration_file=bundled.path(calibration),
                            ekf_params=bundled.ekf_sim_params(), history=True)
    runner.ekf.set_prior_map(prior)
    t, pose, truth = [], [], []
    for tt, tp, _ in feed(runner, sim_events(sim)):
        t.append(tt)
        pose.append(runner.ekf.pose()[0])
        truth.append(tp)
    t, pose, truth = np.array(t), np.array(pose), np.array(truth)
    sm = runner.ekf.smooth()
    assert sorted(sm.landmarks) == sorted(prior)
    for mid, (m, c, _) in prior.items():
        d = sm.landmarks[mid][0] - m
        assert float(d.dot(np.linalg.solve(c, d))) < 9.0, (mid, d)
    sp, _ = sm.poses_at(t)
    ate_ekf = np.sqrt(np.mean(np.sum((pose[:, :2] - truth[:, :2]) ** 2, axis=1)))
    ate_s = np.sqrt(np.mean(np.sum((sp[:, :2] - truth[:, :2]) ** 2, axis=1)))
    assert ate_s < ate_ekf, (ate_s, ate_ekf)
    # a jump back by 10 s: the filter resets and so does its history
    n_before = runner.ekf.history_length()
    t_new = float(t[-1]) - 10.0
    for k in range(50):
        runner.odom(t_new + 0.02 * k, 0.1, 0.0, (0.0, 0.0, 0.0))
    assert runner.ekf.counters()['resets'] == 1
    h = runner.ekf.recorder.history
    assert len(h) == 49 < n_before and h.t0 == pytest.approx(t_new)
    sm2 = runner.ekf.smooth()
    assert sm2.key_t[0] == pytest.approx(t_new) and sm2.key_t[-1] == pytest.approx(t_new + 0.98)


def test_a_frame_before_the_first_odometry_is_smoothed_at_the_first_key():
    """The EKF applies a frame stamped up to max_marker_age before its first odometry at the
    initial pose; the smoother keeps its sightings (at the first key) instead of losing them."""
    pipe = EkfSlamPipeline({'min_sightings': 1}, history=True)
    assert pipe.on_odom(10.0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]).status is Status.FIRST
    cov = np.eye(2) * 1e-4
    assert pipe.on_markers(9.9, [(7, [1.0, 0.0], cov)]).status is Status.OK
    t = 10.0
    for k in range(40):
        t += 0.02
        pipe.on_odom(t, [0.1, 0.0, 0.0], None)
        if k % 10 == 9:
            assert pipe.on_markers(t, [(7, [1.0 - 0.1 * (t - 10.0), 0.0], cov)]).status is Status.OK
    assert len(pipe.recorder.history.frames) == 5 and pipe.recorder.history.frames[0][0] == 9.9
    sm = pipe.smooth()
    assert sm.stats['sightings'] == 5 and sm.observations == {7: 5}
    assert sm.key_t[0] == 10.0


def test_lost_robot_inflation_is_recorded_and_optional():
    """The EKF's inflation (added to P_rr at a frame) is in the history; with
    ``inflations=True`` it is added, rotated into the previous key's frame, to the odometry
    factor into that frame's key, and nowhere else."""
    h = RunHistory([0.0, 0.0, 0.0], np.eye(3) * 1e-6)
    stamps = 1.0 + 0.05 * np.arange(21)
    for a, b in zip(stamps[:-1], stamps[1:]):
        h.add_piece(a, b, [0.2, 0.0, 0.3], None)
    infl = np.array([[4e-4, 1e-4, 0.0], [1e-4, 2e-4, 0.0], [0.0, 0.0, 3e-4]])
    h.add_frame(stamps[10], [(5, [1.0, 0.5], np.eye(2) * 1e-4)], [0.5, 0.1, 0.4])
    h.add_frame(stamps[20], [(5, [0.6, 0.2], np.eye(2) * 1e-4)], [0.9, 0.3, 0.8], infl)
    assert h.frames[0][3] is None and np.array_equal(h.frames[1][3], infl)
    off = build_problem(h, ToyIntegrator, toy_integrate, key_spacing=0.0)
    on = build_problem(h, ToyIntegrator, toy_integrate, key_spacing=0.0, inflations=True)
    np.testing.assert_array_equal(off.key_t, [stamps[0], stamps[10], stamps[20]])
    np.testing.assert_allclose(np.linalg.inv(on.inc_info[0]), np.linalg.inv(off.inc_info[0]),
                               rtol=1e-12)
    c, s = math.cos(0.4), math.sin(0.4)          # the previous key's (filtered) yaw
    T = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(np.linalg.inv(on.inc_info[1]) - np.linalg.inv(off.inc_info[1]),
                               T.dot(infl).dot(T.T), rtol=1e-9, atol=1e-15)
