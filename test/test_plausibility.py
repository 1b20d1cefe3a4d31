"""core.plausibility and its use by the pipeline, NoisyOdometry and the corrector: each check
at its boundary, refusals counted with the state untouched, a reset only from a plausible
message, a real gap in the stamps accepted after the confirmations."""
import math

import numpy as np
import pytest

from ar_markers_correction.core import plausibility
from ar_markers_correction.core.corrector import MarkerCorrector
from ar_markers_correction.core.odom_noise import NoisyOdometry
from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.pipeline import EkfSlamPipeline

NAN = float('nan')
R = np.eye(2) * 1e-3


def test_twist_limits_at_their_boundary():
    lim = plausibility.OdometryLimits({'max_linear_speed': 1.4, 'max_angular_speed': 6.3})
    assert lim.twist_ok([1.4, -1.4, -6.3])
    assert not lim.twist_ok([1.4 + 1e-9, 0.0, 0.0])
    assert not lim.twist_ok([0.0, -1.5, 0.0])
    assert not lim.twist_ok([0.0, 0.0, 6.3 + 1e-9])


def test_stamp_guard_refuses_a_jump_ahead_until_it_is_confirmed():
    g = plausibility.StampGuard(1.0, 3)
    assert g.check(10.0, None) is None                  # the first message
    assert g.check(11.0, 10.0) is None                  # exactly max_jump ahead
    assert g.check(0.0, 10.0) is Status.ZERO_STAMP
    assert g.check(0.0, None) is None and g.check(0.0, 0.0) is None  # a run starting at 0
    assert g.check(20.0, 10.0) is Status.FUTURE
    assert g.check(20.02, 10.0) is Status.FUTURE        # the 2nd continuing from it
    assert g.check(20.04, 10.0) is None                 # the 3rd: a real jump
    g.accepted()
    assert g.check(30.0, 10.0) is Status.FUTURE
    assert g.check(10.02, 10.0) is None                 # good data: the jump is forgotten
    g.accepted()
    assert g.check(30.02, 10.0) is Status.FUTURE        # counting starts again
    assert g.check(50.0, 10.0) is Status.FUTURE         # not continuing from 30.02


def test_sighting_limits_range_sigma_and_negative_variance():
    lim = plausibility.SightingLimits({'max_marker_range': 20.0, 'max_marker_sigma': 5.0})
    assert lim.ok(np.array([12.0, 16.0]), R)            # 20 m exactly
    assert not lim.ok(np.array([12.0, 16.001]), R)
    assert lim.ok(np.array([1.0, 0.0]), np.diag([25.0, 1.0]))
    assert not lim.ok(np.array([1.0, 0.0]), np.diag([25.01, 1.0]))
    assert not lim.ok(np.array([1.0, 0.0]), np.eye(2) * 1e18)
    assert not lim.ok(np.array([1.0, 0.0]), np.diag([-1e-3, 1.0]))
    # a correlated covariance: the largest σ is along the diagonal, sqrt(24 + 2) > 5
    assert not lim.ok(np.array([1.0, 0.0]), np.array([[24.0, 2.0], [2.0, 24.0]]))


def test_cap_and_finite_pose():
    assert plausibility.cap(range(5), 3) == ([0, 1, 2], 2)
    assert plausibility.cap([1], 3) == ([1], 0)
    assert plausibility.finite_pose(None) and plausibility.finite_pose((1, 2, 3))
    assert not plausibility.finite_pose((1, NAN, 3)) and not plausibility.finite_pose((1, 2))


def pipeline(**kw):
    return EkfSlamPipeline(dict({'initial_pose_from_odom': True}, **kw))


def test_a_refused_odometry_leaves_the_pipeline_untouched():
    p = pipeline()
    p.on_odom(100.0, [0.2, 0.0, 0.1], (1.0, 2.0, 0.5))
    p.on_odom(100.02, [0.2, 0.0, 0.1], (1.0, 2.0, 0.5))
    before = (p.pose(), p.odom_time(), p.velocity_estimate())
    for stamp, twist, pose, status, key in (
            (100.03, [1e9, 0, 0], None, Status.IMPLAUSIBLE, 'odom_implausible'),
            (0.0, [0.2, 0, 0.1], None, Status.ZERO_STAMP, 'odom_zero_stamp'),
            (1e6, [0.2, 0, 0.1], None, Status.FUTURE, 'odom_future'),
            (50.0, [0.2, 0, 0.1], (NAN, 0.0, 0.0), Status.NON_FINITE, 'odom_bad_origin')):
        assert p.on_odom(stamp, twist, pose).status is status
        assert p.counters()[key] == 1
    after = (p.pose(), p.odom_time(), p.velocity_estimate())
    assert np.array_equal(before[0][0], after[0][0]) and before[1] == after[1]
    assert np.array_equal(before[2][0], after[2][0])
    assert p.counters()['resets'] == 0 and p.counters()['odom'] == 2
    # a reset from a plausible message is still a reset, starting at its pose
    assert p.on_odom(50.0, [0.0, 0.0, 0.0], (3.0, 4.0, 0.0)).status is Status.RESET
    assert np.allclose(p.pose()[0], [3.0, 4.0, 0.0])


def test_a_non_finite_first_pose_waits_for_the_next_good_one():
    p = pipeline()
    assert p.on_odom(10.0, [0, 0, 0], (NAN, 0, 0)).status is Status.NON_FINITE
    assert p.odom_time() is None
    assert p.on_odom(10.02, [0, 0, 0], (1.0, -1.0, 0.3)).status is Status.FIRST
    assert np.allclose(p.pose()[0], [1.0, -1.0, 0.3])
    # without initial_pose_from_odom the pose is not used, so not checked
    q = pipeline(initial_pose_from_odom=False)
    assert q.on_odom(10.0, [0, 0, 0], (NAN, 0, 0)).status is Status.FIRST


def test_a_real_gap_costs_the_confirmations_and_nothing_else():
    p = pipeline()
    for k in range(10):
        p.on_odom(100.0 + 0.02 * k, [0.2, 0.0, 0.0], (0.0, 0.0, 0.0))
    statuses = [p.on_odom(105.0 + 0.02 * k, [0.2, 0.0, 0.0]).status for k in range(4)]
    assert statuses == [Status.FUTURE, Status.OK, Status.OK, Status.OK]
    assert p.counters()['odom_future'] == 1 and p.counters()['resets'] == 0
    assert p.odom_time() == pytest.approx(105.06)


def test_frames_zero_future_implausible_and_capped():
    p = pipeline(max_markers_per_frame=3)
    p.on_odom(100.0, [0, 0, 0], (0, 0, 0))
    assert p.on_markers(0.0, [(16, [1.0, 0.0], R)]).status is Status.ZERO_STAMP
    assert p.on_markers(110.0 + 1e-6, [(16, [1.0, 0.0], R)]).status is Status.FUTURE
    assert p.on_markers(110.0, []).status is Status.QUEUED     # max_frame_lead exactly
    q = pipeline(max_markers_per_frame=3, min_sightings=1, init_min_fraction=0.0)
    q.on_odom(100.0, [0, 0, 0], (0, 0, 0))
    frame = [(16, [1.0, 0.0], np.eye(2) * 1e18), (17, [30.0, 0.0], R), (18, [1.0, 0.5], R),
             (19, [1.0, 1.0], R), (20, [1.0, 1.5], R)]
    assert q.on_markers(100.0, frame).status is Status.OK
    c = q.counters()
    assert c['markers_cut'] == 2 and c['markers_implausible'] == 2
    assert sorted(q.landmarks()) == [18]                      # σ 1e9 never enters the map


def test_noisy_odometry_refuses_a_bad_origin_and_keeps_no_state_of_it():
    n = NoisyOdometry(seed=1)
    assert n.process(10.0, 0.1, 0.0, (NAN, 0.0, 0.0))[0] is Status.NON_FINITE
    status, _, pose, _ = n.process(10.02, 0.1, 0.0, (1.0, 2.0, 0.0))
    assert status is Status.OK and np.allclose(pose, [1.0, 2.0, 0.0])
    n.process(10.04, 0.1, 0.0, (1.0, 2.0, 0.0))
    # a restart carrying a NaN orientation: refused, the integration goes on
    assert n.process(2.0, 0.1, 0.0, (0.0, 0.0, NAN))[0] is Status.NON_FINITE
    for stamp, v, status in ((10.05, 1e9, Status.IMPLAUSIBLE), (0.0, 0.1, Status.ZERO_STAMP),
                             (1e6, 0.1, Status.FUTURE)):
        assert n.process(stamp, v, 0.0, (0.0, 0.0, 0.0))[0] is status
    status, step, pose, cov = n.process(10.06, 0.1, 0.0, (9.0, 9.0, 0.0))
    assert status is Status.OK and step.dt == pytest.approx(0.02) and not step.reset
    assert np.all(np.isfinite(pose)) and pose[0] == pytest.approx(1.0 + 0.04 * step.v, abs=0.01)
    assert n.refused == {'stale': 0, 'non_finite': 2, 'implausible': 1, 'zero_stamp': 1,
                         'future': 1}
    assert n.injector.resets == 0


def test_corrector_implausible_before_any_surface_and_select_caps():
    c = MarkerCorrector()
    assert c.classify(16, 1e9, 0.0, 1.0) == (None, 'implausible')
    assert c.classify(16, 0.0, 0.0, 20.0 + 1e-9)[1] == 'implausible'
    assert c.classify(16, 0.0, 0.0, 19.0)[1] == 'out_of_range'
    keep, cut = c.select([16, 3, 17, 'x', 18, 16.0], 2)
    assert keep == [0, 2] and cut == 2 and c.rejected['unknown_id'] == 2
    with pytest.raises(ValueError, match='plausible_range'):
        MarkerCorrector(plausible_range=math.inf)
