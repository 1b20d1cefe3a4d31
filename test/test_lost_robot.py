"""core.lost_robot directly, with a small fake SLAM filter: the inflation α·P_rr of the robot
block, the number of tries, the σ cap, when a frame counts as all gated."""
import collections
import math

import numpy as np
import pytest

from ar_markers_correction.core import lost_robot
from ar_markers_correction.core.lost_robot import InflateRobot, NeverLost, lost_robot_policy

Decision = collections.namedtuple('Decision', ['accepted', 'reason'])
GATED = Decision(False, 'gated')
ACCEPTED = Decision(True, 'accepted')


class NoReason(object):
    """A decision without a ``reason`` (a student's filter): counts as gated when refused."""

    def __init__(self, accepted):
        self.accepted = accepted


class FakeSlam(object):
    """``P`` and ``get_P`` as the filters have them; ``update_batch`` records the frame and P
    of every call and answers with the next scripted decisions (the last one repeats)."""

    def __init__(self, P, answers):
        self.P = np.array(P, dtype=float)
        self.answers = list(answers)
        self.calls = []

    def get_P(self):
        return self.P.copy()

    def update_batch(self, ys, Rs, ss):
        self.calls.append((ys, Rs, ss, self.P.copy()))
        return self.answers.pop(0) if len(self.answers) > 1 else self.answers[0]


def _params(**kw):
    base = {'lost_robot_inflation': 0.5}
    base.update(kw)
    return lost_robot.OPTIONS.merge(base)


def _P(rng, n_landmarks=2, robot_sigma=0.05):
    """A random SPD covariance with a robot block of about ``robot_sigma``² (small: far
    from the default cap)."""
    n = 3 + 2 * n_landmarks
    a = rng.normal(size=(n, n)) * robot_sigma
    P = a.dot(a.T) + np.eye(n) * robot_sigma ** 2
    return 0.5 * (P + P.T)


def _frame(k=2):
    ys = [np.array([1.0 + i, 0.5]) for i in range(k)]
    Rs = [np.eye(2) * 1e-4 for _ in range(k)]
    return ys, Rs, list(range(k))


def test_policy_is_never_lost_for_alpha_zero_and_inflate_for_positive_alpha():
    assert isinstance(lost_robot_policy(lost_robot.OPTIONS.merge()), NeverLost)
    assert isinstance(lost_robot_policy(_params(lost_robot_inflation=0.0)), NeverLost)
    policy = lost_robot_policy(_params(lost_robot_inflation=0.25))
    assert isinstance(policy, InflateRobot) and policy.alpha == 0.25


def test_never_lost_returns_the_decisions_untouched_and_no_inflation():
    decisions = [GATED, GATED]
    out, inflation, tries = NeverLost().retry(object(), *(_frame() + (decisions,)))
    assert out is decisions and tries == 0
    np.testing.assert_array_equal(inflation, np.zeros((3, 3)))


def test_one_inflation_adds_alpha_times_the_robot_block_and_nothing_else():
    rng = np.random.default_rng(1)
    P = _P(rng)
    alpha = 0.5
    slam = FakeSlam(P, [[ACCEPTED, GATED]])
    ys, Rs, ss = _frame()
    out, inflation, tries = InflateRobot(_params(lost_robot_inflation=alpha)).retry(
        slam, ys, Rs, ss, [GATED, GATED])
    assert tries == 1 and out == [ACCEPTED, GATED]
    expected = P.copy()
    for r in range(3):
        for c in range(3):
            expected[r, c] = (1.0 + alpha) * P[r, c]
    np.testing.assert_allclose(slam.P, expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(slam.P[3:, :], P[3:, :])      # landmarks and cross terms
    np.testing.assert_array_equal(slam.P[:3, 3:], P[:3, 3:])
    np.testing.assert_allclose(inflation, alpha * P[:3, :3], rtol=0, atol=1e-15)


def test_the_frame_is_retried_with_the_same_sightings_on_the_inflated_p():
    rng = np.random.default_rng(2)
    P = _P(rng)
    slam = FakeSlam(P, [[GATED, GATED], [ACCEPTED, ACCEPTED]])
    ys, Rs, ss = _frame()
    InflateRobot(_params(lost_robot_inflation=1.0)).retry(slam, ys, Rs, ss, [GATED, GATED])
    assert len(slam.calls) == 2
    for k, (y, R, s, P_seen) in enumerate(slam.calls):
        assert y is ys and R is Rs and s is ss
        np.testing.assert_allclose(P_seen[:3, :3], 2.0 ** (k + 1) * P[:3, :3], rtol=1e-14)


def test_k_inflations_give_one_plus_alpha_to_the_k_and_report_the_sum():
    rng = np.random.default_rng(3)
    P = _P(rng)
    alpha, k = 0.3, 3
    answers = [[GATED, GATED]] * (k - 1) + [[ACCEPTED, GATED]]
    slam = FakeSlam(P, answers)
    out, inflation, tries = InflateRobot(_params(lost_robot_inflation=alpha)).retry(
        slam, *(_frame() + ([GATED, GATED],)))
    assert tries == k and out == [ACCEPTED, GATED]
    np.testing.assert_allclose(slam.P[:3, :3], (1 + alpha) ** k * P[:3, :3], rtol=1e-13)
    np.testing.assert_allclose(inflation, ((1 + alpha) ** k - 1) * P[:3, :3], rtol=1e-13)
    np.testing.assert_allclose(slam.P[:3, :3] - P[:3, :3], inflation, rtol=1e-12, atol=1e-18)


def test_stops_after_max_tries_when_everything_stays_gated():
    rng = np.random.default_rng(4)
    P = _P(rng, robot_sigma=0.01)
    slam = FakeSlam(P, [[GATED, GATED, GATED]])
    params = _params(lost_robot_inflation=0.1, lost_robot_max_tries=4)
    out, inflation, tries = InflateRobot(params).retry(slam, *(_frame(3) + ([GATED] * 3,)))
    assert tries == 4 and len(slam.calls) == 4
    assert out == [GATED] * 3
    np.testing.assert_allclose(inflation, (1.1 ** 4 - 1) * P[:3, :3], rtol=1e-13)


def test_no_retry_for_fewer_than_min_markers_sightings():
    slam = FakeSlam(np.eye(5) * 1e-4, [[ACCEPTED]])
    out, inflation, tries = InflateRobot(_params(lost_robot_min_markers=2)).retry(
        slam, *(_frame(1) + ([GATED],)))
    assert tries == 0 and slam.calls == [] and out == [GATED]
    np.testing.assert_array_equal(slam.P, np.eye(5) * 1e-4)
    np.testing.assert_array_equal(inflation, np.zeros((3, 3)))


def test_no_retry_when_one_sighting_passes():
    slam = FakeSlam(np.eye(7) * 1e-4, [[ACCEPTED]])
    out, _, tries = InflateRobot(_params()).retry(slam, *(_frame(2) + ([GATED, ACCEPTED],)))
    assert tries == 0 and slam.calls == [] and out == [GATED, ACCEPTED]


@pytest.mark.parametrize('other', ['non_finite', 'singular'])
def test_no_retry_when_a_sighting_was_refused_for_another_reason_than_the_gate(other):
    slam = FakeSlam(np.eye(7) * 1e-4, [[ACCEPTED]])
    decisions = [GATED, Decision(False, other)]
    _, _, tries = InflateRobot(_params()).retry(slam, *(_frame(2) + (decisions,)))
    assert tries == 0 and slam.calls == []


def test_a_refused_decision_without_reason_counts_as_gated():
    slam = FakeSlam(np.eye(7) * 1e-4, [[NoReason(True), NoReason(False)]])
    out, _, tries = InflateRobot(_params()).retry(
        slam, *(_frame(2) + ([NoReason(False), NoReason(False)],)))
    assert tries == 1 and out[0].accepted


def test_position_sigma_cap_stops_the_inflation_before_exceeding_it():
    # σ_y 0.1 m (the larger of x, y), α = 3 doubles σ: 0.2, 0.4 pass a 0.5 m cap, 0.8 not
    P = np.diag([0.0025, 0.01, 1e-6, 1.0, 1.0])
    slam = FakeSlam(P, [[GATED, GATED]])
    params = _params(lost_robot_inflation=3.0, lost_robot_max_tries=10,
                     lost_robot_max_sigma=[0.5, 10.0])
    _, inflation, tries = InflateRobot(params).retry(slam, *(_frame(2) + ([GATED, GATED],)))
    assert tries == 2
    assert math.sqrt(slam.P[1, 1]) == pytest.approx(0.4, rel=1e-14)
    assert math.sqrt(slam.P[1, 1]) * 2.0 > 0.5
    np.testing.assert_allclose(inflation, 15.0 * P[:3, :3], rtol=1e-14)


def test_yaw_sigma_cap_stops_the_inflation_before_exceeding_it():
    # σ_yaw 0.05 rad, α = 3: 0.1, 0.2 pass a 0.3 rad cap, 0.4 not
    P = np.diag([1e-6, 1e-6, 0.0025, 1.0, 1.0])
    slam = FakeSlam(P, [[GATED, GATED]])
    params = _params(lost_robot_inflation=3.0, lost_robot_max_tries=10,
                     lost_robot_max_sigma=[10.0, 0.3])
    _, _, tries = InflateRobot(params).retry(slam, *(_frame(2) + ([GATED, GATED],)))
    assert tries == 2
    assert math.sqrt(slam.P[2, 2]) == pytest.approx(0.2, rel=1e-14)


def test_no_inflation_at_all_when_the_first_one_would_pass_the_cap():
    P = np.diag([0.9, 0.9, 0.01, 1.0, 1.0])     # σ 0.95 m; ·√1.5 > 1 m
    slam = FakeSlam(P, [[ACCEPTED, ACCEPTED]])
    params = _params(lost_robot_inflation=0.5, lost_robot_max_sigma=[1.0, 1.0])
    out, inflation, tries = InflateRobot(params).retry(slam, *(_frame(2) + ([GATED, GATED],)))
    assert tries == 0 and slam.calls == [] and out == [GATED, GATED]
    np.testing.assert_array_equal(slam.P, P)
    np.testing.assert_array_equal(inflation, np.zeros((3, 3)))


def test_inflated_p_stays_symmetric_positive_semidefinite():
    rng = np.random.default_rng(5)
    for trial in range(20):
        P = _P(rng, n_landmarks=int(rng.integers(1, 5)))
        slam = FakeSlam(P, [[GATED, GATED]])
        params = _params(lost_robot_inflation=float(rng.uniform(0.1, 2.0)))
        InflateRobot(params).retry(slam, *(_frame(2) + ([GATED, GATED],)))
        np.testing.assert_array_equal(slam.P, slam.P.T)
        assert np.linalg.eigvalsh(slam.P).min() >= -1e-15
        # P only grew: the added part is PSD
        assert np.linalg.eigvalsh(slam.P - P).min() >= -1e-15
