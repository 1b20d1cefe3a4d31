"""core.landmark_init.LandmarkInitializer directly: agreement around the median of the last
``min_sightings`` sightings, the oldest sighting leaving on disagreement, the timeout (these
tests switch the rate condition off), the rate over the last ``init_window`` frames and the
exclusion around mapped landmarks."""
import numpy as np

from ar_markers_correction.core import landmark_init
from ar_markers_correction.core.landmark_init import LandmarkInitializer


def _init(**kw):
    kw.setdefault('init_min_fraction', 0.0)   # the agreement tests: no rate condition
    return LandmarkInitializer(landmark_init.OPTIONS.merge(kw))


def test_defaults_are_three_sightings_15_cm_and_2_s():
    init = _init()
    assert (init.need, init.agreement, init.timeout) == (3, 0.15, 2.0)


def test_not_added_before_min_sightings():
    init = _init(min_sightings=3)
    assert init.offer(0.0, 7, np.array([1.0, 1.0])) is False
    assert init.offer(0.1, 7, np.array([1.0, 1.0])) is False
    assert init.offer(0.2, 7, np.array([1.0, 1.0])) is True


def test_min_sightings_below_one_adds_at_the_first_sighting():
    init = _init(min_sightings=0)
    assert init.need == 1
    assert init.offer(0.0, 7, np.array([3.0, -1.0])) is True


def test_sightings_within_agreement_of_their_median_are_added():
    # median of x: 1.0; distances 0.14, 0, 0.14 <= 0.15
    init = _init(min_sightings=3, init_agreement=0.15)
    for k, x in enumerate((0.86, 1.0, 1.14)):
        ok = init.offer(0.1 * k, 4, np.array([x, 2.0]))
    assert ok is True


def test_sightings_just_inside_agreement_are_added():
    # 0.149 from the median against 0.15
    init = _init(min_sightings=3, init_agreement=0.15)
    for k, y in enumerate((-0.149, 0.0, 0.149)):
        ok = init.offer(0.1 * k, 4, np.array([1.0, y]))
    assert ok is True


def test_a_sighting_beyond_agreement_of_the_median_blocks_the_addition():
    # median of x: 1.0; 1.16 is 0.16 > 0.15 from it
    init = _init(min_sightings=3, init_agreement=0.15)
    for k, x in enumerate((1.0, 1.0, 1.16)):
        ok = init.offer(0.1 * k, 4, np.array([x, 2.0]))
    assert ok is False


def test_agreement_is_a_euclidean_distance_in_the_plane():
    # each coordinate 0.1 from the median, distance 0.1·√2 ≈ 0.141: inside 0.15, outside 0.14
    pts = ([0.0, 0.0], [0.1, 0.1], [0.2, 0.2])
    inside, outside = _init(init_agreement=0.15), _init(init_agreement=0.14)
    for k, p in enumerate(pts):
        a = inside.offer(0.1 * k, 1, np.array(p))
        b = outside.offer(0.1 * k, 1, np.array(p))
    assert a is True and b is False


def test_disagreement_drops_the_oldest_so_the_next_agreeing_sighting_adds():
    init = _init(min_sightings=3, init_agreement=0.1)
    assert init.offer(0.0, 9, np.array([5.0, 5.0])) is False       # an outlier first
    assert init.offer(0.1, 9, np.array([1.0, 1.0])) is False
    assert init.offer(0.2, 9, np.array([1.02, 1.0])) is False      # [outlier, a, b] disagree
    assert [s[0] for s in init.candidates[9]] == [0.1, 0.2]         # the outlier left
    assert init.offer(0.3, 9, np.array([1.0, 1.03])) is True        # [a, b, c] agree


def test_one_outlier_among_agreeing_sightings_is_enough_to_refuse():
    # the median of 5 ignores the outlier, but every sighting must lie near it
    init = _init(min_sightings=5, init_agreement=0.1)
    pts = ([1.0, 0.0], [1.01, 0.0], [0.99, 0.0], [1.0, 0.01], [1.5, 0.0])
    res = [init.offer(0.1 * k, 2, np.array(p)) for k, p in enumerate(pts)]
    assert res == [False] * 5
    assert len(init.candidates[2]) == 4


def test_only_the_last_min_sightings_are_judged():
    # an agreeing candidate not accepted keeps growing: its older sightings no longer count
    init = _init(min_sightings=2, init_agreement=0.1)
    init.offer(0.0, 3, np.array([9.0, 9.0]))
    init.offer(0.1, 3, np.array([0.0, 0.0]))     # disagree: 9, 9 leaves
    assert init.offer(0.2, 3, np.array([0.05, 0.0])) is True
    # last two (0.05, 0.2): 0.075 from their median; all three would put 0.2 at 0.15
    assert init.offer(0.3, 3, np.array([0.2, 0.0])) is True


def test_ids_are_candidates_independently():
    init = _init(min_sightings=2, init_agreement=0.1)
    assert init.offer(0.0, 1, np.array([1.0, 1.0])) is False
    assert init.offer(0.1, 2, np.array([1.0, 1.0])) is False
    assert init.offer(0.2, 1, np.array([1.0, 1.0])) is True
    assert len(init.candidates[2]) == 1


def test_accept_removes_the_candidate_so_it_starts_again():
    init = _init(min_sightings=2)
    init.offer(0.0, 5, np.array([1.0, 1.0]))
    assert init.offer(0.1, 5, np.array([1.0, 1.0])) is True
    init.accept(5)
    assert 5 not in init.candidates
    assert init.offer(0.2, 5, np.array([1.0, 1.0])) is False


def test_forget_drops_candidates_unseen_for_longer_than_the_timeout():
    init = _init(candidate_timeout=2.0)
    init.offer(1.0, 10, np.array([0.0, 0.0]))
    init.offer(2.0, 11, np.array([0.0, 0.0]))
    init.offer(0.5, 12, np.array([0.0, 0.0]))
    init.offer(2.5, 12, np.array([0.0, 0.0]))     # seen again: its last sighting counts
    assert init.forget(3.0) == 0                  # 10: exactly 2 s, kept
    assert init.forget(3.5) == 1                  # 10: 2.5 s
    assert sorted(init.candidates) == [11, 12]
    assert init.forget(4.25) == 1                 # 11: 2.25 s; 12: 1.75 s
    assert sorted(init.candidates) == [12]


def test_reset_forgets_every_candidate():
    init = _init(min_sightings=2)
    init.offer(0.0, 1, np.array([0.0, 0.0]))
    init.offer(0.0, 2, np.array([0.0, 0.0]))
    init.reset()
    assert init.candidates == {}
    assert init.offer(0.1, 1, np.array([0.0, 0.0])) is False


def test_random_tight_clusters_are_added_and_spread_ones_are_not():
    rng = np.random.default_rng(21)
    for trial in range(50):
        centre = rng.uniform(-5.0, 5.0, size=2)
        # within ±0.05 of the centre: at most 0.1·√2 < 0.15 from their median
        tight = centre + rng.uniform(-0.05, 0.05, size=(3, 2))
        init = _init(min_sightings=3, init_agreement=0.15)
        res = [init.offer(0.1 * k, trial, p) for k, p in enumerate(tight)]
        assert res == [False, False, True]
        far = tight.copy()
        far[1] = centre + np.array([0.5, 0.0])
        far[2] = centre - np.array([0.5, 0.0])
        init = _init(min_sightings=3, init_agreement=0.15)
        res = [init.offer(0.1 * k, trial, p) for k, p in enumerate(far)]
        assert res == [False, False, False]


def test_rate_defaults_are_6_of_the_last_7_frames_and_25_cm():
    init = LandmarkInitializer(landmark_init.OPTIONS.merge({}))
    assert (init.window, init.need_in_window, init.exclusion) == (7, 6, 0.25)


def _frames(init, seen_in, n, mid=7, xy=(1.0, 1.0)):
    """Offer ``mid`` in the frames 1..n listed in ``seen_in``; the frames it was added in."""
    added = []
    for k in range(1, n + 1):
        init.frame()
        if k in seen_in and init.offer(0.1 * k, mid, np.array(xy)):
            added.append(k)
    return added


def test_a_marker_seen_in_every_frame_is_added_at_the_fifth():
    init = _init(init_min_fraction=0.5, init_window=10)
    assert _frames(init, set(range(1, 11)), 10)[0] == 5


def test_agreeing_sightings_in_few_frames_are_not_added():
    # 4 agreeing sightings in every 10 frames (< 5): never, however long it goes on
    init = _init(init_min_fraction=0.5, init_window=10)
    assert _frames(init, set(k for k in range(1, 201) if k % 10 in (1, 2, 3, 4)), 200) == []
    # the same id then seen in 5 of 10 frames: added at its fifth sighting in the window
    init = _init(init_min_fraction=0.5, init_window=10)
    assert _frames(init, {1, 3, 5, 7, 9}, 10) == [9]
    assert _frames(_init(init_min_fraction=0.5, init_window=10), {1, 3, 5, 7, 11}, 12) == []


def test_a_ten_percent_misread_stream_is_never_added():
    # 6 of the last 7 frames: P(Binomial(7, 0.1) >= 6) = 6.4e-6 per frame (0.02 in this
    # run); with 5 of 10 it is 1.6e-3 per frame: 5 additions expected in 3000 frames
    rng = np.random.default_rng(3)
    init = LandmarkInitializer(landmark_init.OPTIONS.merge({}))      # the defaults
    seen = set(int(k) for k in np.nonzero(rng.random(3000) < 0.1)[0] + 1)
    assert len(seen) > 250
    assert _frames(init, seen, 3000) == []
    assert _frames(_init(init_min_fraction=0.5, init_window=10), seen, 3000) != []


def test_near_mapped_is_a_euclidean_distance_below_init_exclusion():
    init = _init(init_exclusion=0.25)
    mapped = [0.0, 0.0, 2.0, 1.0]
    assert init.near_mapped(np.array([2.0 + 0.249, 1.0]), mapped) is True
    assert init.near_mapped(np.array([2.0, 1.0 - 0.17]), mapped) is True
    assert init.near_mapped(np.array([0.18, 0.18]), mapped) is False     # 0.2546 m
    assert init.near_mapped(np.array([0.0, 0.0]), []) is False
    assert _init(init_exclusion=0.0).near_mapped(np.array([0.0, 0.0]), mapped) is False
