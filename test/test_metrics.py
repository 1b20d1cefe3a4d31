"""Unit tests of the trajectory and map metrics of ar_markers_correction.evaluation (association,
alignment, errors, rpe, consistency, landmark_map, tum, metrics): closed forms and independent
computations."""
import math

import numpy as np
import pytest

from ar_markers_correction.core.transforms import rot2
from ar_markers_correction.evaluation import (alignment, association, consistency, errors,
                                              landmark_map, metrics, rpe, tum)
from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.filters.gating import chi2_threshold


def curvy_trajectory(n=400, dt=0.1, t0=1000.0):
    """A smooth figure with turns through +-pi: stamps (n,), poses (n, 3)."""
    t = t0 + dt * np.arange(n)
    s = t - t0
    x = 2.0 * np.cos(0.15 * s) + 0.3 * s
    y = 1.5 * np.sin(0.23 * s)
    yaw = wrap_angle(0.4 * s + 0.5 * np.sin(0.3 * s))
    return t, np.column_stack([x, y, yaw])


def se2_apply(theta, tr, poses):
    c, s = math.cos(theta), math.sin(theta)
    out = np.array(poses, dtype=float)
    out[:, 0] = c * poses[:, 0] - s * poses[:, 1] + tr[0]
    out[:, 1] = s * poses[:, 0] + c * poses[:, 1] + tr[1]
    out[:, 2] = wrap_angle(poses[:, 2] + theta)
    return out


def homogeneous(p):
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([[c, -s, p[0]], [s, c, p[1]], [0.0, 0.0, 1.0]])


# -- alignment -------------------------------------------------------------------------------

def test_rigidly_moved_trajectory_aligns_back_with_the_transform_recovered():
    t, ref = curvy_trajectory()
    theta, tr = 2.5, np.array([3.0, -1.0])
    est = se2_apply(theta, tr, ref)               # est = T ref, so ref = T^-1 est
    raw = errors.ate(est, ref)
    al = errors.ate(est, ref, align=True)
    assert raw['rmse'] > 1.0
    assert al['rmse'] < 1e-9 and al['max'] < 1e-9
    inv_theta = -theta
    c, s = math.cos(inv_theta), math.sin(inv_theta)
    inv_tr = -np.array([c * tr[0] - s * tr[1], s * tr[0] + c * tr[1]])
    assert al['alignment']['theta'] == pytest.approx(inv_theta, abs=1e-12)
    assert al['alignment']['tx'] == pytest.approx(inv_tr[0], abs=1e-9)
    assert al['alignment']['ty'] == pytest.approx(inv_tr[1], abs=1e-9)
    assert errors.heading_error(est, ref, al['alignment']['theta'])['rms'] < 1e-12
    assert errors.heading_error(est, ref)['rms'] == pytest.approx(abs(wrap_angle(theta)))


def test_alignment_is_the_least_squares_optimum_of_noisy_points():
    rng = np.random.RandomState(3)
    a = rng.uniform(-5, 5, size=(50, 2))
    b = alignment.transform_points(a, -1.1, [0.5, 2.0]) + 0.2 * rng.randn(50, 2)
    theta, tr = alignment.align_se2(a, b)

    def cost(th, t):
        return np.sum((alignment.transform_points(a, th, t) - b) ** 2)
    best = cost(theta, tr)
    for d in (1e-4, -1e-4):                       # every perturbation costs more
        assert cost(theta + d, tr) > best
        assert cost(theta, tr + [d, 0.0]) > best
        assert cost(theta, tr + [0.0, d]) > best
    # and it is a proper rotation: a mirrored set cannot be aligned onto
    mirrored = a * [1.0, -1.0]
    th_m, tr_m = alignment.align_se2(a, mirrored)
    assert np.sum((alignment.transform_points(a, th_m, tr_m) - mirrored) ** 2) > 1.0


def test_constant_offset_gives_the_offset_raw_and_zero_aligned():
    t, ref = curvy_trajectory()
    est = ref + [0.3, 0.4, 0.0]
    raw = errors.ate(est, ref)
    for key in ('rmse', 'mean', 'median', 'max', 'min'):
        assert raw[key] == pytest.approx(0.5, abs=1e-12)
    assert raw['std'] == pytest.approx(0.0, abs=1e-12)
    al = errors.ate(est, ref, align=True)
    assert al['rmse'] < 1e-12
    assert al['alignment']['theta'] == pytest.approx(0.0, abs=1e-12)
    assert (al['alignment']['tx'], al['alignment']['ty']) == (pytest.approx(-0.3),
                                                              pytest.approx(-0.4))


def test_error_stats_closed_form():
    s = errors.error_stats([1.0, 2.0, 3.0, 10.0])
    assert s['rmse'] == pytest.approx(math.sqrt(114.0 / 4.0))
    assert (s['mean'], s['median'], s['min'], s['max'], s['n']) == (4.0, 2.5, 1.0, 10.0, 4)
    assert s['std'] == pytest.approx(math.sqrt((9 + 4 + 1 + 36) / 4.0))
    assert math.isnan(errors.error_stats([])['rmse']) and errors.error_stats([])['n'] == 0


# -- association -----------------------------------------------------------------------------

def test_interpolation_is_exact_for_linear_motion_with_yaw_through_pi():
    t_ref = 50.0 + 0.1 * np.arange(100)
    s = t_ref - 50.0
    ref = np.column_stack([1.0 + 0.5 * s, -2.0 + 0.2 * s, wrap_angle(2.8 + 0.3 * s)])
    rng = np.random.RandomState(0)
    tq = np.sort(rng.uniform(t_ref[0], t_ref[-1], 200))
    poses, valid = association.interpolate_poses(t_ref, ref, tq, max_gap=0.15)
    assert valid.all()
    sq = tq - 50.0
    assert np.allclose(poses[:, 0], 1.0 + 0.5 * sq, atol=1e-12)
    assert np.allclose(poses[:, 1], -2.0 + 0.2 * sq, atol=1e-12)
    assert np.allclose(wrap_angle(poses[:, 2] - (2.8 + 0.3 * sq)), 0.0, atol=1e-12)


def test_association_respects_max_gap_range_and_exact_stamps():
    t_ref = np.array([0.0, 0.1, 0.2, 1.2, 1.3])            # a 1 s hole between 0.2 and 1.2
    ref = np.column_stack([t_ref, np.zeros(5), np.zeros(5)])
    t_est = np.array([-0.05, 0.05, 0.2, 0.7, 1.2, 1.25, 1.4])
    a = association.associate(t_est, np.zeros((7, 3)), t_ref, ref, max_gap=0.15)
    assert list(a.index) == [1, 2, 4, 5]                     # outside, in the hole: dropped
    assert np.allclose(a.ref[:, 0], [0.05, 0.2, 1.2, 1.25])
    a = association.associate(t_est, np.zeros((7, 3)), t_ref, ref, max_gap=2.0)
    assert list(a.index) == [1, 2, 3, 4, 5]


@pytest.mark.parametrize('y0, y1, expected', [
    (3.0, -3.0, -math.pi),                 # across +-pi: the short arc, not through 0
    (-3.0, 3.0, -math.pi),
    (math.pi - 0.1, -math.pi + 0.3, math.pi + 0.1 - 2 * math.pi),
    (0.2, -0.4, -0.1),
])
def test_yaw_interpolates_along_the_short_arc(y0, y1, expected):
    ref = np.array([[0.0, 0.0, y0], [0.0, 0.0, y1]])
    poses, valid = association.interpolate_poses([0.0, 1.0], ref, [0.5], max_gap=1.0)
    assert valid[0]
    assert wrap_angle(poses[0, 2] - expected) == pytest.approx(0.0, abs=1e-12)
    assert -math.pi <= poses[0, 2] < math.pi


def test_heading_and_pose_errors_wrap():
    est = np.array([[0.0, 0.0, math.pi - 0.01], [0.0, 0.0, -math.pi + 0.02], [0, 0, 0.5]])
    ref = np.array([[0.0, 0.0, -math.pi + 0.01], [0.0, 0.0, math.pi - 0.02], [0, 0, 0.2]])
    e = errors.pose_errors(est, ref)
    assert np.allclose(e[:, 2], [-0.02, 0.04, 0.3], atol=1e-12)
    h = errors.heading_error(est, ref)
    assert h['rms'] == pytest.approx(math.sqrt((0.02 ** 2 + 0.04 ** 2 + 0.3 ** 2) / 3), abs=1e-12)
    assert h['max_abs'] == pytest.approx(0.3, abs=1e-12)


def test_sort_trajectory_sorts_and_keeps_the_last_duplicate():
    t = [2.0, 1.0, 2.0, 3.0, float('nan')]
    poses = np.arange(15, dtype=float).reshape(5, 3)
    cov = np.arange(5)
    ts, ps, cs = association.sort_trajectory(t, poses, cov)
    assert list(ts) == [1.0, 2.0, 3.0]
    assert list(ps[:, 0]) == [3.0, 6.0, 9.0]
    assert list(cs) == [1, 2, 3]
    with pytest.raises(ValueError, match='increase strictly'):
        association.check_trajectory([0.0, 1.0, 1.0], np.zeros((3, 3)))


# -- RPE -------------------------------------------------------------------------------------

def test_rpe_of_a_constant_speed_error():
    t = 0.1 * np.arange(201)
    ref = np.column_stack([0.5 * t, np.zeros_like(t), np.zeros_like(t)])
    est = np.column_stack([0.55 * t, np.zeros_like(t), np.zeros_like(t)])   # 0.05 m/s drift
    r = rpe.rpe(t, est, ref, delta=1.0, unit='s')
    assert r['n_pairs'] == 201 - 10
    assert r['trans']['rmse'] == pytest.approx(0.05, abs=1e-9)
    assert r['trans']['max'] == pytest.approx(0.05, abs=1e-9)
    assert r['rot']['max'] == pytest.approx(0.0, abs=1e-12)
    d = rpe.rpe(t, est, ref, delta=1.0, unit='m', rel_tol=0.01)          # 1 m of truth = 2 s
    assert d['n_pairs'] == 201 - 20
    assert d['trans']['rmse'] == pytest.approx(0.1, abs=1e-9)
    # evo's 10 % distance tolerance also takes the 0.9 m and 0.95 m pairs at the end
    d = rpe.rpe(t, est, ref, delta=1.0, unit='m')
    assert d['n_pairs'] == 201 - 20 + 2 and d['trans']['min'] == pytest.approx(0.09, abs=1e-9)


def test_rpe_of_a_constant_turn_rate_error():
    t = 0.02 * np.arange(501)
    ref = np.column_stack([np.zeros_like(t), np.zeros_like(t), wrap_angle(0.8 * t)])
    est = np.column_stack([np.zeros_like(t), np.zeros_like(t), wrap_angle(0.83 * t)])
    r = rpe.rpe(t, est, ref, delta=1.0, unit='s')
    assert r['n_pairs'] == 501 - 50
    assert r['rot']['mean'] == pytest.approx(0.03, abs=1e-9)
    assert r['rot']['max'] == pytest.approx(0.03, abs=1e-9)
    assert r['trans']['max'] == pytest.approx(0.0, abs=1e-12)


def test_rpe_matches_homogeneous_matrices_and_ignores_alignment():
    rng = np.random.RandomState(5)
    t, ref = curvy_trajectory(300)
    drift = np.cumsum(rng.randn(300, 3) * [0.01, 0.01, 0.005], axis=0)
    est = ref + drift
    est[:, 2] = wrap_angle(est[:, 2])
    r = rpe.rpe(t, est, ref, 1.0, 's')
    i, j = rpe.relative_pairs(t, 1.0, rel_tol=0.01)
    assert i.size == 300 - 10 and np.all(j - i == 10)
    trans, rot = [], []
    for a, b in zip(i, j):
        q = np.linalg.inv(homogeneous(ref[a])).dot(homogeneous(ref[b]))
        p = np.linalg.inv(homogeneous(est[a])).dot(homogeneous(est[b]))
        e = np.linalg.inv(q).dot(p)
        trans.append(math.hypot(e[0, 2], e[1, 2]))
        rot.append(abs(math.atan2(e[1, 0], e[0, 0])))
    assert r['trans']['rmse'] == pytest.approx(np.sqrt(np.mean(np.square(trans))), rel=1e-10)
    assert r['rot']['rmse'] == pytest.approx(np.sqrt(np.mean(np.square(rot))), rel=1e-10)
    moved = rpe.rpe(t, se2_apply(1.3, [4.0, -2.0], est), ref, 1.0, 's')
    assert moved['trans']['rmse'] == pytest.approx(r['trans']['rmse'], rel=1e-10)
    assert moved['rot']['rmse'] == pytest.approx(r['rot']['rmse'], rel=1e-10)


def test_relative_pairs_tolerance_and_ties():
    s = np.array([0.0, 0.5, 0.5, 0.5, 1.0, 1.04, 3.0])
    i, j = rpe.relative_pairs(s, 0.5, rel_tol=0.1)
    # from 0: first of the 0.5 run; from the 0.5s: 1.0; from 1.0 and 1.04: nothing near 1.5
    assert list(zip(i, j)) == [(0, 1), (1, 4), (2, 4), (3, 4)]
    i, j = rpe.relative_pairs([0.0, 1.05, 1.2], 1.0, rel_tol=0.01)
    assert i.size == 0
    # equally far below and above the target: the earlier sample (numpy's argmin, as evo)
    i, j = rpe.relative_pairs([0.0, 0.75, 1.25], 1.0, rel_tol=0.25)
    assert list(zip(i, j)) == [(0, 1)]


# -- NEES ------------------------------------------------------------------------------------

def random_covariances(rng, n, d):
    a = rng.randn(n, d, d) * 0.3
    return np.einsum('nij,nkj->nik', a, a) + 0.01 * np.eye(d)[None]


def test_nees_of_samples_from_their_covariance_is_close_to_the_dof():
    rng = np.random.RandomState(42)
    n = 4000
    p = random_covariances(rng, n, 3)
    e = np.einsum('nij,nj->ni', np.linalg.cholesky(p), rng.randn(n, 3))
    v = consistency.nees(e, p)
    ref = np.array([ei.dot(np.linalg.solve(pi, ei)) for ei, pi in zip(e[:50], p[:50])])
    assert np.allclose(v[:50], ref, rtol=1e-9)
    s = consistency.nees_summary(v, 3)
    lo, hi = s['band']
    assert lo < 3.0 < hi and s['mean_in_band']
    assert abs(s['mean'] - 3.0) < 0.1
    assert s['median'] == pytest.approx(chi2_threshold(0.5, 3), abs=0.15)   # 2.366
    assert s['fraction_in_sample_band'] == pytest.approx(0.95, abs=0.015)
    over = consistency.nees_summary(consistency.nees(2.0 * e, p), 3)              # overconfident x4
    assert not over['mean_in_band'] and over['mean'] > hi


def test_nees_band_of_the_mean():
    lo, hi = consistency.nees_band(1, 2)
    assert (lo, hi) == (pytest.approx(-2 * math.log(0.975)), pytest.approx(-2 * math.log(0.025)))
    lo, hi = consistency.nees_band(10000, 3)
    half = 1.959964 * math.sqrt(2.0 * 3 / 10000)             # normal approximation
    assert lo == pytest.approx(3.0 - half, abs=2e-3) and hi == pytest.approx(3.0 + half, abs=2e-3)
    assert consistency.nees_band(100, 3)[1] == pytest.approx(chi2_threshold(0.975, 300) / 100)


def test_nees_marks_non_positive_definite_covariances():
    e = np.ones((3, 2))
    p = np.array([np.eye(2), np.diag([1.0, 0.0]), np.full((2, 2), np.nan)])
    v = consistency.nees(e, p)
    assert v[0] == pytest.approx(2.0) and np.isnan(v[1]) and np.isnan(v[2])
    s = consistency.nees_summary(v, 2)
    assert s['n'] == 1 and s['n_invalid'] == 2


def test_monte_carlo_nees_is_the_stamp_by_stamp_mean_against_its_band():
    rng = np.random.RandomState(7)
    runs = [rng.chisquare(3, size=k) for k in (500, 480, 510, 490)]      # cut to 480 stamps
    runs[1][10] = 40.0                                                    # one stamp far out
    s = consistency.monte_carlo_nees(runs, 3)
    mean = np.array([sum(r[i] for r in runs) / 4.0 for i in range(480)])
    lo, hi = chi2_threshold(0.025, 12) / 4.0, chi2_threshold(0.975, 12) / 4.0
    assert s['n'] == 4 and s['stamps'] == 480
    assert np.allclose(s['mean'], mean, rtol=1e-12)
    assert s['band'] == [pytest.approx(lo), pytest.approx(hi)]
    assert s['average'] == pytest.approx(np.sum(mean) / 480.0)
    inside = sum(1 for m in mean if lo <= m <= hi) / 480.0
    assert s['inside'] == pytest.approx(inside) and 0.85 < inside < 1.0 and mean[10] > hi
    assert s['final'] == mean[-1] and s['largest'] == pytest.approx(max(mean))
    over = consistency.monte_carlo_nees([4.0 * r for r in runs], 3)        # overconfident x4
    assert over['inside'] < 0.2 and over['average'] > hi


def test_monte_carlo_nees_refuses_no_run():
    with pytest.raises(ValueError):
        consistency.monte_carlo_nees([], 3)
    with pytest.raises(ValueError):
        consistency.monte_carlo_nees([np.ones(3), np.ones(0)], 3)


# -- full trajectory report ------------------------------------------------------------------

def test_evaluate_trajectory_on_offset_stamps():
    t_ref, ref = curvy_trajectory(500, dt=0.02)
    t_est = t_ref[::5] + 0.013                               # other stamps, inside the reference
    true_at = association.interpolate_poses(t_ref, ref, t_est, 0.05)[0]
    est = se2_apply(0.2, [0.1, -0.3], true_at[:-1])
    cov = np.tile(np.diag([0.01, 0.01, 0.001]), (est.shape[0], 1, 1))
    out = metrics.evaluate_trajectory(t_est[:-1], est, t_ref, ref, cov, max_gap=0.05)
    assert out['n_associated'] == est.shape[0]
    assert out['ate_aligned']['rmse'] < 1e-9
    assert out['ate_raw']['rmse'] > 0.1
    assert out['heading_raw']['rms'] == pytest.approx(0.2, abs=1e-9)
    assert out['heading_aligned']['rms'] < 1e-9
    assert out['rpe_time']['trans']['max'] < 1e-9 and out['rpe_distance']['n_pairs'] > 0
    assert out['nees']['n'] == est.shape[0] and out['nees']['mean'] > 3.0
    with pytest.raises(ValueError, match='no estimate sample'):
        metrics.evaluate_trajectory(t_est + 100.0, true_at, t_ref, ref)


# -- landmark map ----------------------------------------------------------------------------

def test_map_error_raw_aligned_missing_extra_and_nees():
    truth = {20: (0.13, 0.0, 0.25), 17: (1.23, 0.6, 0.25), 19: (2.76, 0.76, 0.25),
             18: (1.04, 1.87, 0.25), 21: (0.0, 2.68, 0.25)}
    theta, tr = 0.1, np.array([0.2, -0.1])
    est = {}
    for mid in (20, 17, 19, 18):                             # 21 missing
        est[mid] = (alignment.transform_points([truth[mid][:2]], theta, tr)[0], 0.01 * np.eye(2))
    est[30] = (np.array([5.0, 5.0]), 0.01 * np.eye(2))        # extra
    inverse = (-theta, -rot2(-theta).dot(tr))
    out = landmark_map.map_error(est, truth, trajectory_alignment=inverse)
    assert out['matched'] == [17, 18, 19, 20]
    assert out['missing'] == [21] and out['extra'] == [30]
    errs = [np.hypot(*(est[m][0] - np.array(truth[m][:2]))) for m in out['matched']]
    assert out['rmse_raw'] == pytest.approx(np.sqrt(np.mean(np.square(errs))), rel=1e-12)
    assert out['rmse_trajectory_aligned'] < 1e-12
    assert out['rmse_map_aligned'] < 1e-12
    assert out['map_alignment']['theta'] == pytest.approx(-theta, abs=1e-12)
    assert out['per_landmark']['19']['nees'] == pytest.approx(errs[2] ** 2 / 0.01, rel=1e-9)
    assert out['nees']['n'] == 4 and out['nees']['dof'] == 2


def test_landmark_nees_of_samples_from_their_covariance():
    rng = np.random.RandomState(7)
    p = random_covariances(rng, 3000, 2)
    e = np.einsum('nij,nj->ni', np.linalg.cholesky(p), rng.randn(3000, 2))
    truth = dict((k, (0.0, 0.0)) for k in range(3000))
    est = dict((k, (e[k], p[k])) for k in range(3000))
    s = landmark_map.map_error(est, truth)['nees']
    assert s['band'][0] < 2.0 < s['band'][1] and s['mean_in_band']


# -- TUM -------------------------------------------------------------------------------------

def test_tum_round_trip(tmp_path):
    t, poses = curvy_trajectory(200)
    t = t + 1.6e9                                            # epoch-sized stamps
    poses[0, 2] = math.pi - 1e-9
    poses[1, 2] = -math.pi
    path = str(tmp_path / 'traj.tum')
    tum.write_tum(path, t, poses)
    with open(path) as f:
        rows = [ln.split() for ln in f if not ln.startswith('#')]
    assert len(rows) == 200 and all(len(r) == 8 for r in rows)
    q = np.array(rows, dtype=float)[:, 4:]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-11)
    assert np.all(np.array(rows, dtype=float)[:, 3] == 0.0)
    t2, p2 = tum.read_tum(path)
    assert np.allclose(t2, t, atol=1e-6, rtol=0)
    assert np.allclose(p2[:, :2], poses[:, :2], atol=1e-9, rtol=0)
    assert np.allclose(wrap_angle(p2[:, 2] - poses[:, 2]), 0.0, atol=1e-11)


def test_read_tum_names_the_bad_line(tmp_path):
    path = tmp_path / 'bad.tum'
    path.write_text('# comment\n\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n')
    with pytest.raises(ValueError, match=r'bad.tum:4'):
        tum.read_tum(str(path))


def test_quaternion_yaw_of_a_tilted_quaternion():
    # yaw 0.7 after roll 0.2 (ZYX: q = q_yaw * q_roll) still reads as yaw 0.7
    qy = np.array([0.0, 0.0, math.sin(0.35), math.cos(0.35)])
    qr = np.array([math.sin(0.1), 0.0, 0.0, math.cos(0.1)])
    x1, y1, z1, w1 = qy
    x2, y2, z2, w2 = qr
    q = [w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
         w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2]
    assert tum.quaternions_to_yaw([q])[0] == pytest.approx(0.7, abs=1e-12)
