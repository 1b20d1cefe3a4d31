"""``bench/consistency``'s split runs: parts written with ``--save`` and read back with
``--merge`` give the table of one process over all their runs; a run in two parts is refused.

The runs here are synthetic (chi-square NEES, Gaussian errors): the table's figures are
checked against sums written out here, not against the bench's own summary.
"""
import importlib.machinery
import importlib.util
import math
import os

import numpy as np
import pytest

from ar_markers_correction.filters.gating import chi2_threshold

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope='module')
def bench():
    path = os.path.join(ROOT, 'bench', 'consistency')
    loader = importlib.machinery.SourceFileLoader('bench_consistency', path)
    spec = importlib.util.spec_from_loader('bench_consistency', loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def synthetic_results(runs, filters=('invariant', 'textbook'), worlds=('gazebo_sim', 'cirs_real')):
    """{(world, 10, filter, run): (NEES (K,), errors (K, 2), aligned ATE)}, inserted in the
    reverse of the table's order; runs of different lengths."""
    rng = np.random.RandomState(3)
    out = {}
    for world in worlds:
        for name in filters:
            for k in reversed(runs):
                n = 200 + 7 * k
                scale = 2.5 if name == 'textbook' else 1.0
                out[(world, 10, name, k)] = (scale * rng.chisquare(3, size=n),
                                             0.02 * rng.randn(n, 2), 0.01 + 0.002 * k)
    return out


def cells(line):
    return [c.strip() for c in line.strip('|').split('|')]


def test_parts_merge_to_the_table_of_all_runs(bench, tmp_path):
    results = synthetic_results(range(5))
    part_a = dict((key, v) for key, v in results.items() if key[3] < 2)
    part_b = dict((key, v) for key, v in results.items() if key[3] >= 2)
    bench.save(str(tmp_path / 'a.npz'), part_a, 'head a')
    bench.save(str(tmp_path / 'b.npz'), part_b, 'head b')
    merged, heads = bench.load([str(tmp_path / 'a.npz'), str(tmp_path / 'b.npz')])
    assert heads == ['a.npz: head a', 'b.npz: head b']
    assert sorted(merged) == sorted(results)
    for key, (nees, err, aligned) in results.items():
        assert np.array_equal(merged[key][0], nees) and np.array_equal(merged[key][1], err)
        assert merged[key][2] == aligned
    lines = bench.table(merged)
    assert lines == bench.table(results)
    rows = [cells(line) for line in lines[2:]]
    assert [r[:4] for r in rows] == [['cirs_real', '10', 'textbook', '5'],
                                     ['cirs_real', '10', 'invariant', '5'],
                                     ['gazebo_sim', '10', 'textbook', '5'],
                                     ['gazebo_sim', '10', 'invariant', '5']]


def test_a_line_of_the_table_against_sums_written_out(bench):
    results = synthetic_results(range(4), filters=('textbook',), worlds=('cirs_real',))
    row = cells(bench.table(results)[2])
    runs = [results[('cirs_real', 10, 'textbook', k)] for k in range(4)]
    n = 200                                                   # the shortest run
    mean = [sum(r[0][i] for r in runs) / 4.0 for i in range(n)]
    lo, hi = chi2_threshold(0.025, 12) / 4.0, chi2_threshold(0.975, 12) / 4.0
    inside = 100.0 * sum(1 for m in mean if lo <= m <= hi) / n
    sq = [e[0] ** 2 + e[1] ** 2 for r in runs for e in r[1]]    # every stamp of every run
    assert float(row[4]) == pytest.approx(sum(mean) / n, abs=0.005)
    assert row[5] == '[%.2f, %.2f]' % (lo, hi)
    assert float(row[6].rstrip(' %')) == pytest.approx(inside, abs=0.5)
    assert float(row[7]) == pytest.approx(mean[-1], abs=0.005)
    assert float(row[8]) == pytest.approx(max(mean), abs=0.005)
    assert float(row[9]) == pytest.approx(math.sqrt(sum(sq) / len(sq)), abs=0.0005)
    assert float(row[10]) == pytest.approx(0.013, abs=0.0006)
    assert float(row[4]) > 6.0 and float(row[6].rstrip(' %')) < 50    # 2.5x overconfident
    row = cells(bench.tenths_table(results)[2])
    assert float(row[3].rstrip(' %')) == pytest.approx(
        100.0 * sum(1 for m in mean if m > hi) / n, abs=0.5)
    assert float(row[4].rstrip(' %')) == pytest.approx(
        100.0 * sum(1 for m in mean if m < lo) / n, abs=0.5)
    tenths = [float(v) for v in row[5].split()]
    assert tenths == pytest.approx([sum(mean[20 * i:20 * i + 20]) / 20 for i in range(10)],
                                   abs=0.005)


def test_a_run_in_two_parts_is_refused(bench, tmp_path):
    results = synthetic_results(range(3), filters=('fej',), worlds=('cirs_real',))
    bench.save(str(tmp_path / 'a.npz'), results, 'a')
    bench.save(str(tmp_path / 'b.npz'), dict((key, v) for key, v in results.items()
                                             if key[3] == 1), 'b')
    with pytest.raises(ValueError, match='run 1 of cirs_real, 10 laps, fej'):
        bench.load([str(tmp_path / 'a.npz'), str(tmp_path / 'b.npz')])
