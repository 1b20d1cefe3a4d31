"""calibration.noise_fit: the maximum-likelihood odometry noise recovers the σ model that
generated seeded residuals, the window sums and the true increments are the closed forms, and
the estimate_noise tool turns a run with a ground truth into the EKF's YAML."""
import math

import numpy as np
import pytest

from ar_markers_correction.calibration import noise_fit
from ar_markers_correction.core.pipeline import merge_params


def test_window_sums_are_the_integrals_of_the_speed_powers():
    a = np.array([0.0, 0.5, 1.0, 3.0])
    b = np.array([0.5, 1.0, 3.0, 3.5])
    v = np.array([0.2, -0.4, 0.3, 0.1])
    w = np.array([0.1, 0.0, -0.5, 0.2])
    S = noise_fit.window_sums((a, b, v, w), [0.25, 1.25, 3.5], max_dt=1.5)
    # window 1: 0.25 s at |v| 0.2, 0.5 s at 0.4, 0.25 s at 0.3
    np.testing.assert_allclose(S[0, 0], [1.0, 0.05 + 0.2 + 0.075, 0.01 + 0.08 + 0.0225])
    np.testing.assert_allclose(S[0, 2], [1.0, 0.025 + 0.0 + 0.125, 0.0025 + 0.0625])
    # window 2: the 2 s piece counts max_dt = 1.5 s of which 1.25 s fall inside, then 0.5 s
    np.testing.assert_allclose(S[1, 0], [1.25 + 0.5, 0.3 * 1.25 + 0.05,
                                         0.09 * 1.25 + 0.005])


def test_truth_increments_in_the_start_frame():
    t = np.array([0.0, 1.0, 2.0])
    pose = np.array([[1.0, 2.0, math.pi / 2], [1.0, 3.0, math.pi], [0.0, 3.0, -math.pi / 2]])
    inc = noise_fit.truth_increments(t, pose, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(inc, [[1.0, 0.0, math.pi / 2], [1.0, 0.0, math.pi / 2]],
                               atol=1e-12)


@pytest.mark.parametrize('a_true, b_true', [(0.3, 0.02), (0.2, 0.05)])
def test_the_fit_recovers_the_model_that_made_the_residuals(a_true, b_true):
    rng = np.random.default_rng(4)
    n, tau = 3000, 1.0
    # ten 0.1 s pieces per window, the speed changing little within one (as a robot drives):
    # the speed and constant terms are told apart across windows
    speeds = rng.uniform(0.0, 0.5, size=(n, 1)) + rng.uniform(-0.02, 0.02, size=(n, 10))
    speeds = np.abs(speeds)
    dt = 0.1
    S = np.stack([np.full(n, 10 * dt), (speeds * dt).sum(1), (speeds ** 2 * dt).sum(1)], 1)
    V = tau * (a_true ** 2 * S[:, 2] + 2 * a_true * b_true * S[:, 1] + b_true ** 2 * S[:, 0])
    r = rng.normal(0.0, np.sqrt(V))
    a, b = noise_fit.fit_axis(r, S, tau)
    assert a == pytest.approx(a_true, rel=0.15) and b == pytest.approx(b_true, rel=0.15)
    # the residuals normalised by the fitted variances have unit variance
    Vf = tau * (a * a * S[:, 2] + 2 * a * b * S[:, 1] + b * b * S[:, 0])
    assert np.mean(r ** 2 / Vf) == pytest.approx(1.0, abs=0.06)
    assert np.max(np.abs(Vf / V - 1.0)) < 0.15


def test_no_speed_term_for_the_sideways_axis():
    rng = np.random.default_rng(5)
    S = np.stack([np.ones(2000), rng.uniform(0, 0.5, 2000), rng.uniform(0, 0.25, 2000)], 1)
    r = rng.normal(0.0, 0.01, 2000)
    a, b = noise_fit.fit_axis(r, S, 1.0, speed_term=False)
    assert a == 0.0 and b == pytest.approx(0.01, rel=0.08)


def test_pieces_follow_the_hold_rule_delay_and_scale():
    p = merge_params({'odom_twist_hold': 'next', 'odom_delay': 0.2,
                      'odom_twist_scale': [0.9, 1.0, 0.5]})
    a, b, v, w = noise_fit.odometry_pieces([0.0, 1.0, 1.0, 2.0], [1.0, 2.0, 2.0, 3.0],
                                           [0.2, 0.4, 0.4, 0.6], p)
    np.testing.assert_allclose(a, [0.2, 1.2])
    np.testing.assert_allclose(b, [1.2, 2.2])
    np.testing.assert_allclose(v, [0.9, 1.8])
    np.testing.assert_allclose(w, [0.1, 0.2])
    p = merge_params({'odom_twist_hold': 'previous'})
    _, _, v, _ = noise_fit.odometry_pieces([0.0, 1.0, 2.0], [1.0, 2.0, 3.0], [0, 0, 0], p)
    np.testing.assert_allclose(v, [2.0, 3.0])


def test_windows_across_a_truth_gap_are_left_out():
    t = np.array([0.0, 0.1, 0.2, 1.5, 1.6, 3.0])
    ok = noise_fit.good_windows(t, np.array([0.0, 1.0, 2.0, 3.0]), 0.5)
    assert ok.tolist() == [False, False, False]
    t = np.arange(0.0, 3.01, 0.1)
    assert noise_fit.good_windows(t, np.array([0.0, 1.0, 2.0, 3.0]), 0.5).tolist() == [True] * 3


def test_window_inflation_of_correlated_residuals_is_the_ar1_closed_form():
    rng = np.random.RandomState(12)
    runs, n, phi = 40, 300, 0.6
    S = np.tile(np.array([1.0, 0.2, 0.05]), (runs * n, 3, 1))      # 1 s windows, |v| 0.2
    lin, const = [0.3, 0.0, 0.2], [0.02, 0.01, 0.03]
    sd = np.sqrt(np.array([(lin[k] * 0.2 + const[k]) ** 2 for k in range(3)]))
    r, t, g = [], [], []
    for k in range(runs):
        e = np.empty((n, 3))
        e[0] = rng.normal(size=3)
        for i in range(1, n):                  # forward AR(1), sideways and heading white
            e[i] = [phi * e[i - 1, 0] + math.sqrt(1 - phi * phi) * rng.normal(),
                    rng.normal(), rng.normal()]
        r.append(e * sd)
        t.append(np.arange(n, dtype=float))
        g.append(np.full(n, k))
    kappa, lag = noise_fit.window_inflation(np.concatenate(r), S, 1.0, lin, const,
                                            np.concatenate(t), np.concatenate(g), 1.0)
    # rho(k) = 0.6^k: below 0.05 from k = 6 on (bins [4, 8) average ~0.06, [8, 16) ~0.003)
    expected = 1.0 + 2.0 * sum((1.0 - j / float(n)) * phi ** j for j in range(1, 8))
    assert kappa[0] == pytest.approx(expected, rel=0.1) and kappa[0] > 3.0
    assert kappa[1] == pytest.approx(1.0, abs=0.1) and kappa[2] == pytest.approx(1.0, abs=0.1)
