"""core.history directly: RunHistory (copies, t0 / t_end, inflation, snapshot independence),
NoHistory and HistoryRecorder."""
from collections import OrderedDict

import numpy as np
import pytest

from ar_markers_correction.core.history import HistoryRecorder, NoHistory, RunHistory

POSE0 = [1.0, -2.0, 0.5]
COV0 = np.diag([0.01, 0.02, 0.003])


def _frame(rng, ids):
    return [(i, rng.normal(size=2), np.diag(rng.uniform(1e-4, 1e-2, size=2))) for i in ids]


def test_run_history_keeps_copies_of_the_initial_pose_and_covariance():
    pose0 = np.array(POSE0)
    cov0 = COV0.copy()
    h = RunHistory(pose0, cov0)
    pose0[:] = 99.0
    cov0[:] = 99.0
    np.testing.assert_array_equal(h.pose0, POSE0)
    np.testing.assert_array_equal(h.cov0, COV0)
    assert h.pose0.shape == (3,) and h.cov0.shape == (3, 3)


def test_run_history_reshapes_a_flat_covariance_and_a_column_pose():
    h = RunHistory(np.array(POSE0).reshape(3, 1), COV0.reshape(9))
    np.testing.assert_array_equal(h.pose0, POSE0)
    np.testing.assert_array_equal(h.cov0, COV0)


def test_prior_landmarks_get_int_ids_and_2_and_2x2_shapes_in_order():
    prior = OrderedDict([('7', ([1.0, 2.0], [0.1, 0.0, 0.0, 0.2])),
                         (3.0, (np.array([[3.0], [4.0]]), np.eye(2) * 0.3))])
    h = RunHistory(POSE0, COV0, prior)
    assert list(h.prior_landmarks) == [7, 3]
    m, c = h.prior_landmarks[7]
    assert m.shape == (2,) and c.shape == (2, 2)
    np.testing.assert_array_equal(m, [1.0, 2.0])
    np.testing.assert_array_equal(c, [[0.1, 0.0], [0.0, 0.2]])
    np.testing.assert_array_equal(h.prior_landmarks[3][0], [3.0, 4.0])


def test_no_prior_map_gives_an_empty_prior():
    assert len(RunHistory(POSE0, COV0).prior_landmarks) == 0


def test_empty_history_has_no_t0_no_t_end_and_length_zero():
    h = RunHistory(POSE0, COV0)
    assert h.t0 is None and h.t_end is None and len(h) == 0


def test_t0_is_the_first_piece_start_and_t_end_the_last_piece_end():
    h = RunHistory(POSE0, COV0)
    h.add_piece(10.0, 10.02, [0.2, 0.0, 0.1])
    h.add_piece(10.02, 10.04, [0.2, 0.0, 0.1])
    h.add_piece(10.04, 10.07, [0.3, 0.0, 0.0])
    assert h.t0 == 10.0
    assert h.t_end == 10.07
    assert len(h) == 3


def test_add_piece_stores_a_copy_of_the_twist_and_float_stamps():
    h = RunHistory(POSE0, COV0)
    twist = np.array([0.2, 0.01, -0.1])
    extra = np.array([1e-3, 2e-3, 3e-3])
    h.add_piece(np.float32(1), 2, twist, extra)
    twist[:] = 0.0
    start, end, v, ex = h.pieces[0]
    assert type(start) is float and type(end) is float
    np.testing.assert_array_equal(v, [0.2, 0.01, -0.1])
    np.testing.assert_array_equal(ex, [1e-3, 2e-3, 3e-3])


def test_add_frame_converts_sightings_and_copies_the_pose():
    rng = np.random.default_rng(3)
    h = RunHistory(POSE0, COV0)
    sightings = [(np.int64(5), list(rng.normal(size=2)), rng.normal(size=4).tolist())]
    pose = np.array([0.1, 0.2, 0.3])
    h.add_frame(4, sightings, pose)
    pose[:] = 0.0
    stamp, seen, filtered, infl = h.frames[0]
    assert type(stamp) is float and stamp == 4.0
    (mid, y, R), = seen
    assert type(mid) is int and mid == 5
    assert y.shape == (2,) and R.shape == (2, 2)
    np.testing.assert_array_equal(R.reshape(4), sightings[0][2])
    np.testing.assert_array_equal(filtered, [0.1, 0.2, 0.3])
    assert infl is None


def test_add_frame_records_no_inflation_for_none_or_all_zeros():
    h = RunHistory(POSE0, COV0)
    h.add_frame(1.0, [], POSE0, None)
    h.add_frame(2.0, [], POSE0, np.zeros((3, 3)))
    assert h.frames[0][3] is None and h.frames[1][3] is None


def test_add_frame_keeps_a_copy_of_a_nonzero_inflation():
    h = RunHistory(POSE0, COV0)
    infl = np.zeros((3, 3))
    infl[0, 0] = 0.04
    h.add_frame(1.0, [], POSE0, infl.reshape(9))
    infl[0, 0] = 1.0
    expected = np.zeros((3, 3))
    expected[0, 0] = 0.04
    np.testing.assert_array_equal(h.frames[0][3], expected)


def test_snapshot_does_not_change_when_the_history_grows():
    rng = np.random.default_rng(11)
    h = RunHistory(POSE0, COV0, {4: ([1.0, 1.0], np.eye(2))})
    for k in range(5):
        h.add_piece(0.02 * k, 0.02 * (k + 1), rng.normal(size=3))
    h.add_frame(0.1, _frame(rng, [4, 8]), rng.normal(size=3))
    snap = h.snapshot()
    pieces = [(a, b, v.copy(), e) for a, b, v, e in snap.pieces]
    for k in range(5, 9):
        h.add_piece(0.02 * k, 0.02 * (k + 1), rng.normal(size=3))
    h.add_frame(0.18, _frame(rng, [8]), rng.normal(size=3))
    assert len(snap) == 5 and len(snap.frames) == 1
    assert len(h) == 9 and len(h.frames) == 2
    assert snap.t_end == 0.02 * 5
    for (a, b, v, e), (a2, b2, v2, e2) in zip(pieces, snap.pieces):
        assert (a, b, e) == (a2, b2, e2)
        np.testing.assert_array_equal(v, v2)


def test_snapshot_keeps_t0_pose_and_prior_of_the_original():
    h = RunHistory(POSE0, COV0, {4: ([1.0, 2.0], np.eye(2) * 0.5)})
    h.add_piece(3.0, 3.1, [0.1, 0.0, 0.0])
    snap = h.snapshot()
    assert snap.t0 == 3.0
    np.testing.assert_array_equal(snap.pose0, POSE0)
    np.testing.assert_array_equal(snap.cov0, COV0)
    assert list(snap.prior_landmarks) == [4]
    np.testing.assert_array_equal(snap.prior_landmarks[4][0], [1.0, 2.0])
    np.testing.assert_array_equal(snap.prior_landmarks[4][1], np.eye(2) * 0.5)


def test_growing_a_snapshot_does_not_change_the_original():
    h = RunHistory(POSE0, COV0)
    h.add_piece(0.0, 0.1, [0.1, 0.0, 0.0])
    snap = h.snapshot()
    snap.add_piece(0.1, 0.2, [0.1, 0.0, 0.0])
    snap.add_frame(0.2, [], POSE0)
    assert len(h) == 1 and len(h.frames) == 0


def test_no_history_records_nothing_and_refuses_a_snapshot():
    n = NoHistory()
    assert n.enabled is False
    n.restart(POSE0, COV0)
    n.add_piece(0.0, 0.1, [0.1, 0.0, 0.0])
    n.add_frame(0.1, [], POSE0)
    assert len(n) == 0
    with pytest.raises(RuntimeError):
        n.snapshot()


def test_recorder_before_restart_has_length_zero():
    r = HistoryRecorder()
    assert r.enabled is True and len(r) == 0 and r.history is None


def test_recorder_records_pieces_and_frames_into_its_history():
    r = HistoryRecorder()
    r.restart(POSE0, COV0, {2: ([0.0, 1.0], np.eye(2))})
    r.add_piece(0.0, 0.05, [0.1, 0.0, 0.2])
    r.add_piece(0.05, 0.1, [0.1, 0.0, 0.2])
    r.add_frame(0.1, [(2, [0.0, 1.0], np.eye(2) * 1e-4)], [0.0, 0.0, 0.1])
    assert len(r) == 2
    assert r.history.t0 == 0.0 and r.history.t_end == 0.1
    assert [f[0] for f in r.history.frames] == [0.1]
    assert list(r.history.prior_landmarks) == [2]


def test_recorder_restart_begins_an_empty_history_and_leaves_old_snapshots_alone():
    r = HistoryRecorder()
    r.restart(POSE0, COV0)
    r.add_piece(0.0, 0.05, [0.1, 0.0, 0.2])
    before = r.snapshot()
    r.restart([0.0, 0.0, 0.0], np.eye(3))
    assert len(r) == 0 and r.history.t0 is None
    np.testing.assert_array_equal(r.history.pose0, [0.0, 0.0, 0.0])
    r.add_piece(7.0, 7.05, [0.0, 0.0, 0.0])
    assert len(before) == 1 and before.t0 == 0.0
    np.testing.assert_array_equal(before.pose0, POSE0)


def test_recorder_snapshot_is_independent_of_later_messages():
    r = HistoryRecorder()
    r.restart(POSE0, COV0)
    r.add_piece(0.0, 0.05, [0.1, 0.0, 0.2])
    snap = r.snapshot()
    r.add_piece(0.05, 0.1, [0.1, 0.0, 0.2])
    r.add_frame(0.1, [], POSE0)
    assert len(snap) == 1 and snap.frames == []
    assert len(r) == 2
