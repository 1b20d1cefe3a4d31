"""MRCLAM conversion (ar_markers_correction.datasets.mrclam, mrclam_sensor, mrclam_motion and
the bag of ar_markers_correction.tools.mrclam_bag) on the first lines of the real files.

The dataset is read-only and not part of the repository: /work/shared/data/mrclam or
../shared/data/mrclam next to the repository. Without it these tests skip, saying so. Only the
first rows of each robot file are read (``max_rows``), so the tests stay fast.
"""
import math
import os

import numpy as np
import pytest

from ar_markers_correction.datasets import mrclam, mrclam_motion, mrclam_sensor
from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.core.pipeline_runner import PipelineRunner

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = mrclam.find_dataset(dirs=mrclam.DATASET_DIRS + (
    os.path.join(ROOT, '..', 'shared', 'data', 'mrclam'),))
needs_data = pytest.mark.skipif(DATA is None, reason='MRCLAM Dataset 7 not found in %s'
                                % ', '.join(mrclam.DATASET_DIRS))
ROWS = 300                 # sightings read; commands and truth: the first 30 s or so
ROWS_ODOM = 3000
CONFIG = os.path.join(ROOT, 'config', 'mrclam.yaml')


@pytest.fixture(scope='module')
def robot3():
    # Robot 3's first 300 sightings hold a robot (barcode 32 = subject 4) and an unknown
    # barcode (52, lines 237, 239, 261)
    return mrclam.convert(DATA, 3, max_rows={'Measurement': ROWS, 'Odometry': ROWS_ODOM,
                                             'Groundtruth': ROWS_ODOM})


@needs_data
def test_barcodes_map_to_subjects():
    bc = mrclam.read_barcodes(os.path.join(DATA, 'Barcodes.dat'))
    assert len(bc) == 20
    assert (bc[5], bc[14], bc[41], bc[32], bc[23]) == (1, 2, 3, 4, 5)     # the robots
    assert (bc[63], bc[61], bc[90], bc[25]) == (6, 14, 15, 20)
    assert 52 not in bc and 34 not in bc


@needs_data
def test_truth_map_parsed():
    lm = mrclam.read_landmarks(os.path.join(DATA, 'Landmark_Groundtruth.dat'))
    assert sorted(lm) == list(range(6, 21))
    assert lm[6] == pytest.approx((0.58842660, -4.28209684))
    assert lm[20] == pytest.approx((1.24714039, 4.46386435))


@needs_data
def test_robot_sightings_and_unknown_barcodes_are_dropped(robot3):
    raw = mrclam.read_table(mrclam.robot_file(DATA, 3, 'Measurement'), 4, ROWS)
    codes = raw[:, 1].astype(int)
    n_robot = int(np.sum(np.isin(codes, [5, 14, 41, 32, 23])))
    n_unknown = int(np.sum(np.isin(codes, [34, 43, 50, 52])))
    assert n_robot > 0 and n_unknown >= 3
    assert robot3.dropped['robot'] == n_robot
    assert robot3.dropped['unknown_barcode'] == n_unknown
    assert len(robot3.sightings.t) + n_robot + n_unknown + robot3.dropped['before_odom'] == ROWS
    assert set(robot3.sightings.id.tolist()) <= set(range(6, 21))
    # the unknown barcode's lines are gone, the next landmark line keeps its values
    line = raw[236]
    assert int(line[1]) == 52
    assert not np.any((robot3.sightings.t == line[0]) & (robot3.sightings.range == line[2]))


def test_barcodes_to_subjects_reasons():
    subjects, reason = mrclam.barcodes_to_subjects({5: 1, 63: 6, 99: 21}, [63, 5, 52, 99],
                                                   {6: (0.0, 0.0)})
    assert subjects.tolist() == [6, -1, -1, -1]
    assert reason == ['', 'robot', 'unknown_barcode', 'no_truth']


@needs_data
def test_range_bearing_to_optical_by_hand():
    # Robot1_Measurement.dat, first line: 1248446189.249  61  1.682  0.032
    raw = mrclam.read_table(mrclam.robot_file(DATA, 1, 'Measurement'), 4, 1)[0]
    assert raw.tolist() == pytest.approx([1248446189.249, 61, 1.682, 0.032])
    x, y, z = mrclam.range_bearing_to_optical(raw[2], raw[3])
    # by hand: sin 0.032 = 0.0319945, cos 0.032 = 0.9994880
    assert float(x) == pytest.approx(-1.682 * 0.0319945, abs=1e-6)        # -0.0538148
    assert float(z) == pytest.approx(1.682 * 0.9994880, abs=1e-6)         # 1.6811388
    assert float(y) == 0.0
    assert mrclam.optical_to_range_bearing(x, z) == pytest.approx((1.682, 0.032))
    # through the corrector and the static mount of config/mrclam.yaml: (r cos b, r sin b)
    cfg = mrclam.load_config(CONFIG)
    runner = PipelineRunner(**mrclam.runner_args(cfg))
    m = runner.correct([(14, float(x), float(y), float(z))])[0]
    assert m.position[:2] == pytest.approx([1.682 * math.cos(0.032), 1.682 * math.sin(0.032)],
                                           abs=1e-9)
    # a landmark to the left (positive bearing) is at negative optical x, positive base y
    x, _, z = mrclam.range_bearing_to_optical(2.0, math.pi / 6)
    assert (float(x), float(z)) == pytest.approx((-1.0, math.sqrt(3.0)))


@needs_data
def test_frames_group_sightings_of_one_stamp(robot3):
    fr = mrclam.frames(robot3.sightings)
    assert sum(len(d) for _, d in fr) == len(robot3.sightings.t)
    assert all(b[0] > a[0] for a, b in zip(fr, fr[1:]))
    t, dets = fr[0]
    k = np.flatnonzero(robot3.sightings.t == t)
    assert [d[0] for d in dets] == robot3.sightings.id[k].tolist()


@needs_data
def test_odometry_starts_at_the_truth_and_dead_reckons(robot3):
    c = robot3
    start = mrclam.interpolate_truth(c.truth_t, c.truth_pose, [c.odom_t[0]])[0]
    assert c.dead_reckoning[0] == pytest.approx(start)
    assert c.truth_t[0] <= c.odom_t[0] < c.truth_t[1]      # the truth from the first command
    first_truth = mrclam.read_table(mrclam.robot_file(DATA, 3, 'Groundtruth'), 4, 1)[0, 0]
    assert first_truth == pytest.approx(1248446182.116)     # Vicon starts before the commands
    assert c.t_start == math.floor(first_truth)


def test_dead_reckon_by_hand():
    # 1 s straight at 0.5 m/s heading +y, then a quarter circle of radius 1 m (v 1, w 1)
    t = [0.0, 1.0, 1.0 + math.pi / 2]
    out = mrclam.dead_reckon(t, [0.5, 1.0, 0.0], [0.0, 1.0, 0.0], (1.0, 2.0, math.pi / 2))
    assert out[1] == pytest.approx((1.0, 2.5, math.pi / 2))
    assert out[2] == pytest.approx((0.0, 3.5, math.pi), abs=1e-9) or \
        out[2] == pytest.approx((0.0, 3.5, -math.pi), abs=1e-9)


@needs_data
def test_preintegration_is_the_pipelines_motion_model(robot3):
    """mrclam_motion.preintegrate (the smoother's odometry factors) = the EKF's own increment."""
    cfg = mrclam.load_config(CONFIG)
    ekf = dict(cfg['ekf'], initial_pose_sigma=[0.0, 0.0, 0.0])
    c = robot3
    n = 400
    pipe = EkfSlamPipeline(ekf)
    for k in range(n):
        pipe.on_odom(float(c.odom_t[k]), [float(c.odom_v[k]), 0.0, float(c.odom_w[k])],
                     tuple(c.dead_reckoning[k]))
    delay = ekf['odom_delay']
    keys = [c.odom_t[0] + delay, c.odom_t[n - 1] + delay]
    inc, cov, _ = mrclam_motion.preintegrate(mrclam_motion.command_pieces(c, ekf), keys, ekf)
    pose, P = pipe.pose()
    x0 = c.dead_reckoning[0]
    cs, sn = math.cos(x0[2]), math.sin(x0[2])
    expected = [x0[0] + cs * inc[0, 0] - sn * inc[0, 1], x0[1] + sn * inc[0, 0] + cs * inc[0, 1]]
    assert pose[:2] == pytest.approx(expected, abs=2e-4)
    Rw = np.array([[cs, -sn, 0.0], [sn, cs, 0.0], [0.0, 0.0, 1.0]])
    assert Rw.dot(cov[0]).dot(Rw.T) == pytest.approx(P, rel=0.02, abs=1e-8)


@needs_data
def test_config_matches_the_data():
    cfg = mrclam.load_config(CONFIG)
    lm = mrclam.read_landmarks(os.path.join(DATA, 'Landmark_Groundtruth.dat'))
    assert sorted(cfg['accepted_ids']) == sorted(lm)
    assert cfg['mount'] == pytest.approx(mrclam.MOUNT_ARGS)
    args = mrclam.runner_args(cfg)
    runner = PipelineRunner(**args)             # the sections are valid
    assert args['noise'] is False and runner.noisy is None
    # σ along the ray grows with the range; both are the one-sighting robust spread of the
    # data (here robot 3's, whole run) inflated for the correlation of a landmark's errors
    # (estimate_noise: x 6.0 along, x 7.1 across on the five robots)
    dev = runner.corrector.model.deviation
    assert dev(0.0, 2.0)[2] < dev(0.0, 6.0)[2]
    one = mrclam_sensor.fit_sensor_model([mrclam.convert(DATA, 3)])
    for z in (1.0, 3.0, 5.0):
        assert 3.0 < dev(0.0, z)[2] / np.polyval(one['polyZ_dev'], z) < 12.0
    for x in (0.2, 1.0, 2.0):
        assert 3.0 < dev(x, 3.0)[0] / np.polyval(one['polyX_dev'], x) < 12.0


def test_fit_sensor_model_recovers_known_sigmas():
    """Synthetic sightings with σ_range = 0.05 + 0.02 r and 3 cm across the line of sight."""
    rng = np.random.RandomState(3)
    n = 20000
    lm = {6: (0.0, 0.0)}
    truth_xy = np.stack([rng.uniform(1.0, 7.0, n), np.zeros(n)], 1)
    yaw = rng.uniform(-0.5, 0.5, n) + math.pi
    r_true = np.hypot(*truth_xy.T)
    b_true = -(yaw - math.pi)
    r = r_true + (0.05 + 0.02 * r_true) * rng.randn(n)
    b = b_true + 0.03 / r_true * rng.randn(n)
    t = np.arange(n, dtype=float)
    conv = mrclam.Conversion(1, 0.0, t, np.zeros(n), np.zeros(n), t,
                             np.column_stack([truth_xy, yaw]),
                             mrclam.Sightings(t, np.full(n, 6), r, b), lm, {}, None)
    fit = mrclam_sensor.fit_sensor_model([conv])
    z = np.array([2.0, 5.0])
    along = np.polyval(fit['polyZ_dev'], z)
    assert along == pytest.approx(0.05 + 0.02 * z, rel=0.08)
    assert np.polyval(fit['polyX_dev'], [0.2, 1.0, 2.0]) == pytest.approx(0.03, rel=0.08)
    assert fit['n'] == n and fit['max_range'] == pytest.approx(np.max(r))


@needs_data
def test_bag_round_trip(tmp_path, robot3):
    rosbag = pytest.importorskip('rosbag')
    assert rosbag
    from ar_markers_correction.tools import mrclam_bag, sim_bag
    assert mrclam_bag.bag_epoch() == sim_bag.T0
    path = str(tmp_path / 'r3.bag')
    counts = mrclam_bag.write_bag(robot3, path)
    assert counts['/odom'] == len(robot3.odom_t)
    assert counts['/ar_detector/ar_markers'] == len(mrclam.frames(robot3.sightings))
    assert counts['/ground_truth/markers'] == 1
    evs, truth = mrclam_bag.bag_events(path)
    ref = list(mrclam.events(robot3))
    assert [e[0] for e in evs] == [e[0] for e in ref]
    shift = sim_bag.T0 - robot3.t_start
    for a, b in zip(evs[:50], ref[:50]):
        assert a[1] == pytest.approx(b[1] + shift, abs=1e-6)
        if a[0] == 'odom':
            assert a[2] == pytest.approx(b[2]) and a[3] == pytest.approx(b[3], abs=1e-6)
        else:
            assert [d[0] for d in a[2]] == [d[0] for d in b[2]]
            assert np.allclose([d[1:] for d in a[2]], [d[1:] for d in b[2]], atol=1e-9)
    assert truth['landmarks'][6] == pytest.approx(robot3.landmarks[6])
    assert truth['t'][0] >= evs[0][1]
