"""core.landmark_map directly: normalize_prior, initial_state (block-diagonal P0 written
out index by index) and LandmarkBook (slots, observations, entries)."""
from collections import OrderedDict

import numpy as np
import pytest

from ar_markers_correction.core.landmark_map import LandmarkBook, initial_state, normalize_prior


def _spd2(rng):
    a = rng.normal(size=(2, 2))
    return a.dot(a.T) + 0.1 * np.eye(2)


def _prior(rng, ids):
    return OrderedDict((mid, (rng.normal(size=2) * 3.0, _spd2(rng), int(rng.integers(1, 50))))
                       for mid in ids)


def test_normalize_prior_gives_int_ids_in_order_with_shaped_arrays():
    raw = OrderedDict([('12', ([[1.0, 2.0]], [0.1, 0.01, 0.01, 0.2], 4.0)),
                       (3, (np.array([5.0, 6.0]), np.eye(2), 1))])
    out = normalize_prior(raw)
    assert isinstance(out, OrderedDict)
    assert list(out) == [12, 3]
    m, c, n = out[12]
    assert m.shape == (2,) and c.shape == (2, 2) and type(n) is int and n == 4
    np.testing.assert_array_equal(m, [1.0, 2.0])
    np.testing.assert_array_equal(c, [[0.1, 0.01], [0.01, 0.2]])
    assert m.dtype == float


def test_normalize_prior_rejects_a_mean_that_is_not_two_numbers():
    with pytest.raises(ValueError):
        normalize_prior({1: ([1.0, 2.0, 3.0], np.eye(2), 1)})


def test_initial_state_without_prior_is_the_robot_alone():
    pose = np.array([1.0, 2.0, 0.3])
    cov = np.diag([0.1, 0.2, 0.05])
    x0, P0 = initial_state(pose, cov, OrderedDict())
    np.testing.assert_array_equal(x0, pose)
    np.testing.assert_array_equal(P0, cov)


def test_initial_state_stacks_the_pose_and_the_landmark_means_in_prior_order():
    rng = np.random.default_rng(5)
    prior = _prior(rng, [20, 4, 9])
    pose = np.array([0.5, -0.5, 1.0])
    x0, _ = initial_state(pose, np.eye(3), prior)
    assert x0.shape == (3 + 2 * 3,)
    np.testing.assert_array_equal(x0[:3], pose)
    np.testing.assert_array_equal(x0[3:5], prior[20][0])
    np.testing.assert_array_equal(x0[5:7], prior[4][0])
    np.testing.assert_array_equal(x0[7:9], prior[9][0])


def test_initial_state_covariance_is_block_diagonal_robot_then_landmarks():
    rng = np.random.default_rng(6)
    prior = _prior(rng, [1, 2, 3, 4])
    a = rng.normal(size=(3, 3))
    pose_cov = a.dot(a.T) + np.eye(3)
    _, P0 = initial_state(np.zeros(3), pose_cov, prior)
    n = 3 + 2 * 4
    expected = np.zeros((n, n))
    for r in range(3):
        for c in range(3):
            expected[r, c] = pose_cov[r, c]
    for k, (_, cov, _) in enumerate(prior.values()):
        for r in range(2):
            for c in range(2):
                expected[3 + 2 * k + r, 3 + 2 * k + c] = cov[r, c]
    np.testing.assert_array_equal(P0, expected)


def test_initial_state_leaves_robot_landmark_and_landmark_landmark_blocks_zero():
    rng = np.random.default_rng(7)
    prior = _prior(rng, [10, 11])
    _, P0 = initial_state(np.zeros(3), np.ones((3, 3)), prior)
    assert not np.any(P0[:3, 3:]) and not np.any(P0[3:, :3])
    assert not np.any(P0[3:5, 5:7]) and not np.any(P0[5:7, 3:5])


def test_book_of_a_prior_numbers_the_slots_in_prior_order():
    rng = np.random.default_rng(8)
    prior = _prior(rng, [30, 7, 15])
    book = LandmarkBook(prior)
    assert len(book) == 3
    assert book.ids == [30, 7, 15]
    assert [book.slot(m) for m in (30, 7, 15)] == [0, 1, 2]
    assert book.observations == [prior[m][2] for m in (30, 7, 15)]
    assert 7 in book and 8 not in book


def test_empty_book_has_no_landmarks():
    book = LandmarkBook()
    assert len(book) == 0 and 0 not in book and book.ids == []
    with pytest.raises(KeyError):
        book.slot(0)


def test_added_landmark_takes_the_next_slot_with_one_observation():
    book = LandmarkBook(OrderedDict([(5, (np.zeros(2), np.eye(2), 9))]))
    book.add(42)
    book.add(3)
    assert book.slot(42) == 1 and book.slot(3) == 2
    assert book.ids == [5, 42, 3]
    assert book.observations == [9, 1, 1]
    assert len(book) == 3 and 42 in book


def test_entries_read_each_slot_from_the_state_after_the_robot():
    rng = np.random.default_rng(9)
    book = LandmarkBook()
    for mid in (8, 2, 6):
        book.add(mid)
    n = 3 + 2 * 3
    x = rng.normal(size=n)
    a = rng.normal(size=(n, n))
    P = a.dot(a.T)
    out = book.entries(x, P)
    assert list(out) == [8, 2, 6]
    for s, mid in enumerate((8, 2, 6)):
        mean, cov = out[mid]
        np.testing.assert_array_equal(mean, [x[3 + 2 * s], x[4 + 2 * s]])
        np.testing.assert_array_equal(cov, [[P[3 + 2 * s, 3 + 2 * s], P[3 + 2 * s, 4 + 2 * s]],
                                            [P[4 + 2 * s, 3 + 2 * s], P[4 + 2 * s, 4 + 2 * s]]])


def test_entries_are_copies_of_the_state():
    book = LandmarkBook()
    book.add(1)
    x = np.arange(5, dtype=float)
    P = np.eye(5)
    mean, cov = book.entries(x, P)[1]
    mean[:] = -1.0
    cov[:] = -1.0
    np.testing.assert_array_equal(x, np.arange(5, dtype=float))
    np.testing.assert_array_equal(P, np.eye(5))


def test_entries_of_initial_state_give_back_the_prior_map():
    rng = np.random.default_rng(10)
    prior = normalize_prior(_prior(rng, [3, 1, 2]))
    x0, P0 = initial_state(np.array([0.1, 0.2, 0.3]), np.eye(3) * 0.01, prior)
    out = LandmarkBook(prior).entries(x0, P0)
    assert list(out) == [3, 1, 2]
    for mid, (m, c, _) in prior.items():
        np.testing.assert_array_equal(out[mid][0], m)
        np.testing.assert_array_equal(out[mid][1], c)
