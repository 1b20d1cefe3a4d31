"""core.latency: the ring buffer of delays, its percentiles (against numpy.percentile) and
its /diagnostics report."""
import numpy as np
import pytest

from ar_markers_correction.core.latency import (OK, AwaitingOutput, LatencyStats,
                                                LatencyWindow, percentile)


@pytest.mark.parametrize('n', [1, 2, 3, 10, 101, 1000])
def test_percentile_is_numpys_linear_interpolation(n):
    rng = np.random.default_rng(n)
    values = rng.exponential(0.01, n)
    ordered = sorted(values.tolist())
    for q in (0, 1, 25, 50, 73.5, 99, 99.9, 100):
        assert percentile(ordered, q) == pytest.approx(np.percentile(values, q), rel=1e-12)


def test_window_keeps_the_last_size_delays_in_order():
    w = LatencyWindow(4)
    for d in range(1, 7):
        w.add(float(d))
    assert w.values() == [3.0, 4.0, 5.0, 6.0]
    assert (w.count, w.total) == (4, 6)


def test_window_summary_matches_numpy_on_the_last_n_of_seeded_delays():
    rng = np.random.default_rng(7)
    delays = rng.gamma(2.0, 0.004, 2345)
    w = LatencyWindow(500)
    for d in delays:
        w.add(d)
    last = delays[-500:]
    s = w.summary()
    assert s['count'] == 500
    assert s['p50'] == pytest.approx(np.percentile(last, 50), rel=1e-12)
    assert s['p99'] == pytest.approx(np.percentile(last, 99), rel=1e-12)
    assert s['max'] == last.max()
    assert s['p99'] > np.percentile(delays, 99) * 0.5   # a real number, not a default


def test_non_finite_delays_are_ignored_and_bad_sizes_refused():
    w = LatencyWindow(3)
    assert not w.add(float('nan')) and not w.add(float('inf'))
    assert w.add(0.002) and w.values() == [0.002]
    assert LatencyWindow(3).summary() == {'count': 0, 'p50': None, 'p99': None, 'max': None}
    with pytest.raises(ValueError):
        LatencyWindow(0)
    with pytest.raises(ValueError):
        LatencyStats((), 10)


def test_report_gives_every_stage_in_ms_and_the_headline_in_the_message():
    stats = LatencyStats(('detection to pose', 'odometry to pose'), 100, clock='wall')
    level, message, values = stats.report()
    assert level == OK and 'no message yet' in message
    assert dict(values)['detection to pose p99 (ms)'] == '-'
    for d in (0.010, 0.020, 0.030):
        stats.add('detection to pose', d)
    stats.add('odometry to pose', -0.001)       # a clock lagging behind the stamps: kept
    level, message, values = stats.report()
    v = dict(values)
    assert level == OK
    assert message == 'detection to pose: p50 20.00 ms, p99 29.80 ms (last 3)'
    assert v['clock'] == 'wall' and v['window (messages)'] == 100
    assert (v['detection to pose count'], v['detection to pose max (ms)']) == (3, '30.00')
    assert v['odometry to pose p50 (ms)'] == '-1.00'
    with pytest.raises(KeyError):
        stats.add('unknown stage', 0.1)


def test_awaiting_output_measures_each_used_input_once_at_the_publication():
    stats = LatencyStats(('frame to pose',), 10)
    awaiting = AwaitingOutput(stats, 'frame to pose', limit=2)
    assert awaiting.published(5.0) == []
    for t in (1.0, 2.0, 3.0):                   # the oldest is forgotten (limit 2)
        awaiting.used(t)
    assert awaiting.published(3.5) == [1.5, 0.5]
    assert awaiting.published(4.0) == []        # each input counts once
    assert stats.windows['frame to pose'].values() == [1.5, 0.5]
