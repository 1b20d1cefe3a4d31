"""Unit tests of the measuring script (thesis §13.1): ar_markers_correction.calibration.measurement
and the bag path of measure_node (skipped when rosbag is not importable)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from ar_markers_correction.calibration.measurement_files import (read_calibration_table,
                                                                 read_measurement_file)
from ar_markers_correction.calibration.measurement import (MarkerCollector, append_table_row,
                                                           measurement_target)

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


class _Pos(object):
    def __init__(self, x, y, z):
        self.x, self.y, self.z = x, y, z


class _Pose(object):
    def __init__(self, x, y, z):
        self.position = _Pos(x, y, z)


class _Marker(object):
    """Stands for visualization_msgs/Marker (id and pose.position are all that is read)."""

    def __init__(self, mid, x, y, z):
        self.id = mid
        self.pose = _Pose(x, y, z)


# -- the collector -------------------------------------------------------------

def test_collector_keeps_only_the_id_and_stops_at_the_count():
    c = MarkerCollector(16, count=5)
    for i in range(10):
        c.add_frame([_Marker(17, 9.0, 9.0, 9.0), _Marker(16, 1.0 + i, 0.0, 2.0)])
    assert c.done and c.n == 5
    np.testing.assert_array_equal(c.readings[:, 0], [1, 2, 3, 4, 5])
    assert c.other_ids == 5            # the 17s of the five frames that were looked at
    assert c.received == 10
    assert not c.add(16, 0.0, 0.0, 1.0)   # done: nothing more is kept or counted
    assert c.received == 10


def test_collector_takes_one_reading_per_frame_and_counts_the_rest():
    c = MarkerCollector(16, count=10)
    assert c.add_frame([(16, 1.0, 0.0, 2.0), (16, 5.0, 0.0, 5.0), (3, 0.0, 0.0, 1.0)])
    assert not c.add_frame([(3, 0.0, 0.0, 1.0)])
    assert c.n == 1 and c.duplicates == 1 and c.other_ids == 2
    assert c.readings.tolist() == [[1.0, 0.0, 2.0]]


def test_collector_skips_non_finite_readings():
    c = MarkerCollector(16, count=3)
    c.add(16, float('nan'), 0.0, 1.0)
    c.add(16, 1.0, 0.0, float('inf'))
    assert c.n == 0 and c.non_finite == 2
    assert 'not finite' in c.summary()


def test_collector_statistics_are_mean_and_sample_stdev():
    rng = np.random.default_rng(3)
    xyz = rng.normal([1.2, -0.02, 2.1], [0.003, 0.001, 0.004], size=(100, 3))
    c = MarkerCollector(16, count=100)
    for p in xyz:
        c.add(16, *p)
    s = c.statistics()
    assert s.n == 100
    np.testing.assert_allclose([s.x_mean, s.y_mean, s.z_mean], xyz.mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose([s.x_stdev, s.y_stdev, s.z_stdev], xyz.std(axis=0, ddof=1),
                               rtol=1e-12)


def test_collector_refuses_bad_arguments_and_too_few_readings():
    with pytest.raises(ValueError, match='>= 2'):
        MarkerCollector(16, count=1)
    with pytest.raises(ValueError, match='integer'):
        MarkerCollector(1.5)
    c = MarkerCollector(16, count=3)
    c.add(16, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match='at least 2'):
        c.statistics()


def test_collector_writes_the_thesis_file(tmp_path):
    c = MarkerCollector(16, count=4)
    for x, z in [(1.25, 2.13), (1.26, 2.14), (1.27, 2.12), (1.26, 2.15)]:
        c.add(16, x, -0.02, z)
    path = str(tmp_path / '1-2_2.csv')
    row = c.write(path, 1.2, 2.0)
    with open(path) as f:
        lines = f.read().splitlines()
    assert lines[0] == 'xReal,zReal,x_mean,x_stdev,z_mean,z_stdev'
    assert lines[1].split(',')[:2] == ['1.2', '2']
    back = read_measurement_file(path)
    assert back == row
    assert back.x_mean == pytest.approx(1.26) and back.z_stdev == pytest.approx(
        np.std([2.13, 2.14, 2.12, 2.15], ddof=1))


@pytest.mark.parametrize('args, expected', [
    (('1-2_2', None, None, None), (1.2, 2.0, '1-2_2.csv')),
    (('data/1-2_2', None, None, 'ignored'), (1.2, 2.0, 'data/1-2_2.csv')),
    (('0-4_1.csv', None, None, 'out'), (0.4, 1.0, os.path.join('out', '0-4_1.csv'))),
    ((None, -0.4, 1.0, 'out'), (-0.4, 1.0, os.path.join('out', '-0-4_1.csv'))),
    (('1-2_2', 1.2, 2.0, None), (1.2, 2.0, '1-2_2.csv')),
])
def test_measurement_target(args, expected):
    x, z, path = measurement_target(*args)
    assert (x, z) == pytest.approx(expected[:2])
    assert path == expected[2]


@pytest.mark.parametrize('args, message', [
    ((None, None, None), 'no position'),
    ((None, 1.0, None), 'both'),
    (('1-2_2', 1.0, 2.0), 'says'),
    (('1.2-2', None, None), 'xReal'),
])
def test_measurement_target_refuses(args, message):
    with pytest.raises(ValueError, match=message):
        measurement_target(*args)


def test_append_table_row_builds_a_readable_table(tmp_path):
    c = MarkerCollector(16, count=2)
    c.add(16, 1.25, 0.0, 2.13)
    c.add(16, 1.27, 0.0, 2.14)
    table = str(tmp_path / 'table.tsv')
    row = c.write(str(tmp_path / '1-2_2.csv'), 1.2, 2.0)
    append_table_row(table, row)
    append_table_row(table, row._replace(x_real=0.4, z_real=1.0))
    t = read_calibration_table(table)
    assert t.shape == (2, 4)
    np.testing.assert_allclose(t[0], [1.2, 2.0, 1.26, 2.135])
    assert t[1, 0] == 0.4


# -- the bag path (needs rosbag) -------------------------------------------------

def _write_bag(path, frames, topic='/ar_detector/ar_markers'):
    rosbag = pytest.importorskip('rosbag')
    rospy = pytest.importorskip('rospy')
    vm = pytest.importorskip('visualization_msgs.msg')
    with rosbag.Bag(path, 'w') as bag:
        for i, frame in enumerate(frames):
            t = rospy.Time.from_sec(10.0 + i / 15.0)
            arr = vm.MarkerArray()
            for mid, x, y, z in frame:
                m = vm.Marker()
                m.header.stamp = t
                m.header.frame_id = 'camera_color_optical_frame'
                m.id = mid
                m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
                m.pose.orientation.w = 1.0
                arr.markers.append(m)
            bag.write(topic, arr, t)


def _frames(n, seed=0):
    """n frames: marker 16 near (1.26, -0.02, 2.13) after another marker, every 4th frame
    without it."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        frame = [(17, 0.5, 0.0, 1.0)]
        if i % 4 != 3:
            frame.append((16, 1.26 + rng.normal(0, 0.003), -0.02, 2.13 + rng.normal(0, 0.004)))
        out.append(frame)
    return out


def test_collect_from_bag(tmp_path):
    bag = str(tmp_path / 'm.bag')
    frames = _frames(200)
    _write_bag(bag, frames)
    from ar_markers_correction.nodes.measure_node import collect_from_bag
    c = MarkerCollector(16, count=100)
    seen = []
    n_frames = collect_from_bag(c, bag, progress=seen.append)
    assert c.done and c.n == 100
    assert n_frames == 133   # 100 readings need 133 frames when every 4th lacks marker 16
    expected = np.array([f[1][1:] for f in frames if len(f) == 2][:100])
    np.testing.assert_allclose(c.readings, expected, rtol=0, atol=1e-12)
    assert seen[-1] == 1.0 and len(seen) == 100
    assert c.stamps[0] == pytest.approx(10.0)


def test_collect_from_bag_names_a_missing_topic(tmp_path):
    bag = str(tmp_path / 'm.bag')
    _write_bag(bag, _frames(3), topic='/other')
    from ar_markers_correction.nodes.measure_node import collect_from_bag
    with pytest.raises(ValueError, match='no topic /ar_detector/ar_markers.*/other'):
        collect_from_bag(MarkerCollector(16, 10), bag)


def test_main_on_a_bag_writes_the_file_and_the_table(tmp_path, capsys):
    bag = str(tmp_path / 'm.bag')
    _write_bag(bag, _frames(150))
    from ar_markers_correction.nodes.measure_node import main
    name = str(tmp_path / '1-2_2')
    table = str(tmp_path / 'table.tsv')
    assert main([name, '--bag', bag, '--table', table, '--quiet']) == 0
    row = read_measurement_file(name + '.csv')
    assert (row.x_real, row.z_real) == (1.2, 2.0)
    assert row.x_mean == pytest.approx(1.26, abs=0.002)
    assert 0.001 < row.x_stdev < 0.006
    assert read_calibration_table(table).shape == (1, 4)
    out = capsys.readouterr().out
    assert 'wrote %s.csv' % name in out and '100/100 readings' in out
    # the file exists now: refused without --force, before reading anything
    with pytest.raises(SystemExit):
        main([name, '--bag', bag, '--quiet'])
    assert 'exists' in capsys.readouterr().err


def test_main_end_of_bag_fails_unless_partial(tmp_path, capsys):
    bag = str(tmp_path / 'm.bag')
    _write_bag(bag, _frames(20))   # 15 readings of marker 16
    from ar_markers_correction.nodes.measure_node import main
    out_dir = str(tmp_path / 'out')
    assert main(['--x', '0.4', '--z', '1', '--out-dir', out_dir, '--bag', bag, '--quiet']) == 1
    assert 'end of the bag with 15 of 100 readings' in capsys.readouterr().err
    assert not os.path.exists(os.path.join(out_dir, '0-4_1.csv'))
    assert main(['--x', '0.4', '--z', '1', '--out-dir', out_dir, '--bag', bag, '--quiet',
                 '--partial']) == 0
    assert os.path.exists(os.path.join(out_dir, '0-4_1.csv'))
    assert main(['--x', '0.4', '--z', '1', '--out-dir', out_dir, '--bag', bag, '--quiet',
                 '--id', '5', '--force']) == 1
    assert 'Marker 5 was never seen' in capsys.readouterr().err


def test_script_runs_on_a_bag(tmp_path):
    bag = str(tmp_path / 'm.bag')
    _write_bag(bag, _frames(140))
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, 'src') + os.pathsep
               + os.environ.get('PYTHONPATH', ''))
    p = subprocess.run([sys.executable, os.path.join(ROOT, 'scripts', 'measure_marker'),
                        '1-2_2', '--bag', bag, '-n', '50'], cwd=str(tmp_path), env=env,
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert '100 %' in p.stdout          # the progress bar reached the end
    assert read_measurement_file(str(tmp_path / '1-2_2.csv')).x_real == 1.2
