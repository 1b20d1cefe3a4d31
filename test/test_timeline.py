"""core.timeline.Timeline directly, on the real MotionModel and filters: the stale / reset /
queued / too-old rules, the frame queue, and increment_to's exactness (the increment up to a
frame's stamp ⊕ the rest equals the integration of all the pieces, nothing lost or counted
twice) against Euler integration written out in the test."""
import copy
import math

import numpy as np
import pytest

from ar_markers_correction.core import motion_model, timeline
from ar_markers_correction.core.motion_model import MotionModel
from ar_markers_correction.core.options import combine
from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.timeline import Timeline
from ar_markers_correction.filters import TurtlebotVelocityEkf, VelocityIntegrator

TABLE = combine('test', timeline.OPTIONS, motion_model.OPTIONS)


class Recorder(object):
    def __init__(self):
        self.pieces = []

    def add_piece(self, start, end, twist, extra=None):
        self.pieces.append((start, end, np.array(twist, dtype=float)))


def _timeline(**kw):
    params = TABLE.merge(kw)
    rec = Recorder()
    motion = MotionModel(params, TurtlebotVelocityEkf, VelocityIntegrator)
    return Timeline(params, motion, rec), rec


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _euler(pieces):
    """The increment of ``pieces`` (start, end, twist): x ← x + B(ψ) v dt, written out."""
    x = np.zeros(3)
    for a, b, v in pieces:
        dt = b - a
        c, s = math.cos(x[2]), math.sin(x[2])
        x = np.array([x[0] + (c * v[0] - s * v[1]) * dt, x[1] + (s * v[0] + c * v[1]) * dt,
                      _wrap(x[2] + v[2] * dt)])
    return x


def _split(pieces, stamp):
    """The pieces before and after ``stamp``, the one containing it cut in two."""
    before = [(a, min(b, stamp), v) for a, b, v in pieces if a < stamp]
    after = [(max(a, stamp), b, v) for a, b, v in pieces if b > stamp]
    return before, after


def _compose(p, q):
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([p[0] + c * q[0] - s * q[1], p[1] + s * q[0] + c * q[1], _wrap(p[2] + q[2])])


def _close(got, exp, tol=1e-12):
    np.testing.assert_allclose(got[:2], exp[:2], rtol=0, atol=tol)
    assert abs(_wrap(got[2] - exp[2])) < tol


def _drive(tl, rng, t0, n, dt=0.02):
    """Start at ``t0`` and advance ``n`` odometry messages ``dt`` apart with random twists
    (a turning robot); returns the last stamp."""
    tl.motion.start(np.array([0.2, 0.0, 0.5]))
    tl.start(t0)
    t = t0
    for _ in range(n):
        t = t + dt
        tl.advance(t, np.array([0.2, 0.0, 0.5]) + rng.normal(size=3) * [0.05, 0.005, 0.3])
    return t


# -- odometry order ------------------------------------------------------------------------
def test_first_odometry_has_no_order_status():
    tl, _ = _timeline()
    assert tl.odom_order(123.0) is None


def test_later_odometry_has_no_order_status():
    tl, _ = _timeline()
    tl.start(10.0)
    assert tl.odom_order(10.02) is None


def test_odometry_at_the_same_stamp_is_stale():
    tl, _ = _timeline()
    tl.start(10.0)
    assert tl.odom_order(10.0) is Status.STALE


def test_odometry_back_by_at_most_reset_jump_is_stale_beyond_it_a_reset():
    tl, _ = _timeline(reset_jump=1.0)
    tl.start(10.0)
    assert tl.odom_order(9.5) is Status.STALE
    assert tl.odom_order(9.0) is Status.STALE       # exactly reset_jump back
    assert tl.odom_order(8.75) is Status.RESET


def test_start_sets_the_origin_of_the_increments():
    tl, _ = _timeline()
    tl.start(4.0)
    assert tl.t_odom == 4.0 and tl.t_integrated == 4.0 and tl.segments == []
    np.testing.assert_array_equal(tl.integrator.get_x(), np.zeros(3))


# -- frames --------------------------------------------------------------------------------
def test_frame_before_any_odometry_is_no_odom_and_is_not_remembered():
    tl, _ = _timeline()
    assert tl.admit_frame(5.0) is Status.NO_ODOM
    tl.start(1.0)
    assert tl.admit_frame(0.5) is Status.OK         # not stale against the dropped 5.0


def test_frame_up_to_the_odometry_is_ok_newer_is_queued():
    tl, _ = _timeline()
    tl.start(2.0)
    assert tl.admit_frame(1.9) is Status.OK
    assert tl.admit_frame(2.0) is Status.OK
    assert tl.admit_frame(2.05) is Status.QUEUED


def test_frame_older_than_the_last_applied_frame_is_late_an_equal_one_is_not():
    tl, _ = _timeline()
    tl.start(2.0)
    assert tl.admit_frame(1.5) is Status.OK
    tl.increment_to(1.5)                            # applied: a SLAM step at 1.5
    assert tl.t_step == 1.5
    assert tl.admit_frame(1.5) is Status.OK
    assert tl.admit_frame(1.4) is Status.STALE      # late: the pipeline re-filters it
    assert tl.admit_frame(2.5) is Status.QUEUED
    assert tl.admit_frame(1.8) is Status.OK         # a queued frame is not applied yet


def test_the_queue_keeps_stamp_order_whatever_the_arrival_order():
    tl, _ = _timeline()
    tl.start(0.0)
    for stamp, name in ((0.3, 'c'), (0.1, 'a'), (0.2, 'b'), (0.2, 'b2'), (0.4, 'd')):
        tl.queue(stamp, name)
    assert [m for _, m in tl.pending] == ['a', 'b', 'b2', 'c', 'd']


def test_restore_gives_the_increments_of_the_same_odometry_without_the_later_frames():
    # frames at 0.13 and 0.27; restoring the checkpoint taken before the second and applying
    # a late frame at 0.2 first gives exactly what frames 0.13, 0.2, 0.27 in order give
    rng = np.random.default_rng(7)
    twists = [rng.normal(0.0, 0.3, 3) for _ in range(25)]

    def drive(tl, upto):
        t = 0.0
        for k in range(upto):
            t = round(0.02 * (k + 1), 10)
            tl.advance(t, twists[k])
        return t

    def fresh():
        tl, _ = _timeline(max_marker_age=0.3)
        tl.motion.start(np.zeros(3))
        tl.start(0.0)
        return tl

    ref = fresh()
    drive(ref, 25)
    incs = [ref.increment_to(s).get_x() for s in (0.13, 0.2, 0.27)] + [ref.integrator.get_x()]
    tl = fresh()
    drive(tl, 25)
    tl.increment_to(0.13)
    saved = tl.checkpoint()
    tl.increment_to(0.27)
    tl.restore(saved)
    assert tl.t_step == 0.13 and tl.t_integrated == 0.5
    got = [tl.increment_to(s).get_x() for s in (0.2, 0.27)] + [tl.integrator.get_x()]
    for a, b in zip(got, incs[1:]):
        np.testing.assert_array_equal(a, b)


def test_queue_drops_its_oldest_frame_beyond_max_queued_frames():
    tl, _ = _timeline(max_queued_frames=3)
    tl.start(0.0)
    assert [tl.queue(0.1 * k, 'f%d' % k) for k in range(1, 4)] == [False] * 3
    assert tl.queue(0.4, 'f4') is True
    assert [m for _, m in tl.pending] == ['f2', 'f3', 'f4']


def test_next_due_releases_waiting_frames_in_order_once_the_odometry_reaches_them():
    tl, _ = _timeline()
    tl.motion.start(np.zeros(3))
    tl.start(1.0)
    for stamp in (1.01, 1.03, 1.05):
        assert tl.admit_frame(stamp) is Status.QUEUED
        tl.queue(stamp, stamp)
    assert tl.next_due() is None
    tl.advance(1.03, np.zeros(3))
    assert tl.next_due() == (1.01, 1.01)
    assert tl.next_due() == (1.03, 1.03)            # the odometry's own stamp: due
    assert tl.next_due() is None
    tl.advance(1.07, np.zeros(3))
    assert tl.next_due() == (1.05, 1.05)
    assert tl.pending == []


def test_frame_older_than_max_marker_age_behind_the_odometry_is_too_old():
    tl, _ = _timeline(max_marker_age=0.25)
    tl.start(10.0)
    assert tl.too_old(9.75) is False                # exactly max_marker_age
    assert tl.too_old(9.74) is True
    assert tl.too_old(10.0) is False


def test_frame_older_than_the_oldest_kept_segment_is_too_old():
    rng = np.random.default_rng(1)
    tl, _ = _timeline(max_marker_age=0.25)
    t = _drive(tl, rng, 0.0, 10)                    # up to 0.2
    tl.increment_to(0.1)                            # a SLAM step at 0.1
    assert tl.segments[0][0] == 0.1
    assert t - 0.09 < 0.25 and tl.too_old(0.09) is True
    assert tl.too_old(0.1) is False


def test_piece_straddling_the_age_horizon_is_kept_so_a_frame_just_inside_it_splits():
    # odometry 0.02 s apart, max_marker_age 0.25: the horizon falls inside a piece; a frame
    # just after the horizon still finds that piece and is split exactly
    rng = np.random.default_rng(11)
    tl, rec = _timeline(max_marker_age=0.25)
    t = _drive(tl, rng, 0.0, 30)
    stamp = t - 0.245
    assert tl.segments[0][0] < stamp < tl.segments[0][1]
    assert tl.too_old(stamp) is False
    upto = tl.increment_to(stamp)
    before, after = _split(rec.pieces, stamp)
    _close(upto.get_x(), _euler(before))
    _close(tl.integrator.get_x(), _euler(after))


def test_reset_forgets_stamps_increments_and_waiting_frames():
    rng = np.random.default_rng(2)
    tl, _ = _timeline()
    _drive(tl, rng, 5.0, 5)
    tl.admit_frame(6.0)
    tl.queue(6.0, [])
    tl.reset()
    assert tl.t_odom is None and tl.t_integrated is None and tl.t_step is None
    assert tl.pending == [] and tl.segments == []
    assert tl.odom_order(1.0) is None
    assert tl.admit_frame(1.0) is Status.NO_ODOM
    np.testing.assert_array_equal(tl.integrator.get_x(), np.zeros(3))


# -- integration -------------------------------------------------------------------------
def test_integrate_to_before_start_or_backwards_does_nothing():
    tl, rec = _timeline()
    tl.integrate_to(1.0)
    tl.start(2.0)
    tl.integrate_to(2.0)
    tl.integrate_to(1.5)
    assert rec.pieces == [] and tl.segments == [] and tl.t_integrated == 2.0


def test_every_integrated_piece_goes_to_the_recorder_contiguously():
    rng = np.random.default_rng(3)
    tl, rec = _timeline()
    t = _drive(tl, rng, 3.0, 20)
    assert len(rec.pieces) == 20
    assert rec.pieces[0][0] == 3.0 and rec.pieces[-1][1] == t
    for (a, b, _), (a2, _, _) in zip(rec.pieces, rec.pieces[1:]):
        assert b == a2


def test_segments_keep_only_max_marker_age_and_the_rest_is_committed():
    rng = np.random.default_rng(4)
    tl, rec = _timeline(max_marker_age=0.1)
    t = _drive(tl, rng, 0.0, 50)
    assert all(seg[1] >= t - 0.1 for seg in tl.segments)
    assert len(tl.segments) in (5, 6)
    assert tl.segments[-1][1] == t
    # committed ⊕ nothing: the committed pieces are those before the first kept segment
    first = tl.segments[0][0]
    _close(tl.committed.get_x(), _euler([p for p in rec.pieces if p[1] <= first]))
    _close(tl.integrator.get_x(), _euler(rec.pieces))


@pytest.mark.parametrize('hold', ['previous', 'next'])
def test_advance_integrates_the_twist_of_the_hold(hold):
    tl, rec = _timeline(odom_twist_hold=hold)
    tl.motion.start(np.array([0.1, 0.0, 0.0]))
    tl.start(0.0)
    before = tl.motion.velocity.get_x()
    tl.advance(0.02, np.array([0.5, 0.0, 0.2]))
    after = tl.motion.velocity.get_x()
    assert not np.allclose(before, after)
    np.testing.assert_array_equal(rec.pieces[0][2], after if hold == 'previous' else before)
    assert tl.t_odom == 0.02 and rec.pieces[0][:2] == (0.0, 0.02)


# -- increment_to ----------------------------------------------------------------------------
def test_increment_to_a_stamp_inside_a_piece_splits_it_exactly():
    rng = np.random.default_rng(5)
    for _ in range(10):
        tl, rec = _timeline()
        t = _drive(tl, rng, 0.0, 10)
        stamp = t - rng.uniform(0.0, 0.19)
        upto = tl.increment_to(stamp)
        before, after = _split(rec.pieces, stamp)
        _close(upto.get_x(), _euler(before))
        _close(tl.integrator.get_x(), _euler(after))
        _close(_compose(upto.get_x(), tl.integrator.get_x()), _euler(before + after))


def test_increment_to_a_piece_boundary_composes_to_the_unsplit_increment():
    rng = np.random.default_rng(6)
    for k in range(1, 10):
        tl, rec = _timeline()
        _drive(tl, rng, 0.0, 10)
        whole = tl.integrator.get_x()
        upto = tl.increment_to(rec.pieces[k][0])
        _close(_compose(upto.get_x(), tl.integrator.get_x()), whole)
        _close(whole, _euler(rec.pieces))


def test_increment_to_the_odometry_stamp_leaves_a_fresh_increment():
    rng = np.random.default_rng(7)
    tl, rec = _timeline(integrator_P0=2e-8)
    t = _drive(tl, rng, 0.0, 8)
    whole = copy.deepcopy(tl.integrator)
    upto = tl.increment_to(t)
    np.testing.assert_array_equal(upto.get_x(), whole.get_x())
    np.testing.assert_array_equal(upto.get_P(), whole.get_P())
    np.testing.assert_array_equal(tl.integrator.get_x(), np.zeros(3))
    np.testing.assert_array_equal(tl.integrator.get_P(), np.eye(3) * 2e-8)
    assert tl.segments == []


def test_increment_to_keeps_the_pieces_after_the_stamp_as_segments():
    rng = np.random.default_rng(8)
    tl, rec = _timeline()
    _drive(tl, rng, 0.0, 10)
    stamp = 0.135
    tl.increment_to(stamp)
    _, after = _split(rec.pieces, stamp)
    assert [(a, b) for a, b, _, _ in tl.segments] == [(a, b) for a, b, _ in after]
    for (_, _, v, _), (_, _, v2) in zip(tl.segments, after):
        np.testing.assert_array_equal(v, v2)


def test_increment_covariance_is_that_of_the_clipped_pieces_including_committed_ones():
    # the committed part and the kept segments together: every piece since the last SLAM
    # step, in order, clipped at the stamp
    rng = np.random.default_rng(9)
    tl, rec = _timeline(max_marker_age=0.1)
    t = _drive(tl, rng, 0.0, 40)
    stamp = t - 0.047
    assert tl.committed.get_P()[0, 0] > tl.motion.integrator_P0   # something was committed
    upto = tl.increment_to(stamp)
    ref = tl.motion.new_integrator()
    before, _ = _split(rec.pieces, stamp)
    for a, b, v in before:
        tl.motion.integrate_piece(ref, a, b, v)
    np.testing.assert_allclose(upto.get_P(), ref.get_P(), rtol=1e-12, atol=1e-24)
    _close(upto.get_x(), _euler(before))


def test_successive_increments_lose_and_double_count_nothing():
    # frames a little behind the odometry over 4 s, pieces committed between them: the
    # increments ⊕ the current one = all the pieces, split at the frame stamps
    rng = np.random.default_rng(10)
    tl, rec = _timeline(max_marker_age=0.08)
    tl.motion.start(np.array([0.2, 0.0, 0.3]))
    tl.start(0.0)
    t, total, stamps, committed = 0.0, np.zeros(3), [], 0
    for k in range(1, 201):
        t = 0.02 * k
        tl.advance(t, np.array([0.2, 0.0, 0.3]) + rng.normal(size=3) * [0.05, 0.005, 0.2])
        if k % 7 == 0:
            stamp = t - rng.uniform(0.0, 0.06)      # frames 0.14 s apart: in order
            assert tl.admit_frame(stamp) is Status.OK and not tl.too_old(stamp)
            stamps.append(stamp)
            committed += bool(np.any(tl.committed.get_x()))
            total = _compose(total, tl.increment_to(stamp).get_x())
    total = _compose(total, tl.integrator.get_x())
    pieces = rec.pieces
    for stamp in stamps:
        before, after = _split(pieces, stamp)
        pieces = before + after
    _close(total, _euler(pieces), tol=1e-11)
    assert len(stamps) == 28 and committed == 28
