"""End-to-end test of the bag evaluation (tools.bag_io + tools.evaluate + scripts/evaluate).

Writes small bags with the rosbag Python API (no roscore). Skipped cleanly when rosbag or the
package's generated messages (``make build``, then source build_ws/devel/setup.bash) are not
importable.
"""
import json
import math
import os
import pkgutil
import subprocess
import sys

import numpy as np
import pytest

rosbag = pytest.importorskip('rosbag', reason='rosbag (ROS) is not importable here')
genpy = pytest.importorskip('genpy', reason='genpy (ROS) is not importable here')

import ar_markers_correction  # noqa: E402

# With PYTHONPATH=src first, the package's generated messages live in the catkin devel space:
# let the package span both, as catkin's own devel __init__ does.
ar_markers_correction.__path__ = pkgutil.extend_path(ar_markers_correction.__path__,
                                                     'ar_markers_correction')
try:
    from ar_markers_correction.msg import Landmark, LandmarkArray  # noqa: E402
except ImportError:  # pragma: no cover - depends on the machine
    pytest.skip('ar_markers_correction.msg is not built (make build; source '
                'build_ws/devel/setup.bash)', allow_module_level=True)
from nav_msgs.msg import Odometry  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from ar_markers_correction.evaluation import evaluation, metrics, outputs, tum  # noqa: E402
from ar_markers_correction.tools import evaluate  # noqa: E402
from ar_markers_correction.filters.angles import wrap_angle  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORLD = os.path.join(ROOT, 'config', 'worlds', 'cirs_real.yaml')
T0 = 1.6e9
LATE_POSE = [0.7, 0.5, -1.0]


def stamp(t):
    return genpy.Time.from_sec(T0 + t)


def odom_msg(t, pose, cov3=None, frame='odom'):
    m = Odometry()
    m.header.stamp = stamp(t)
    m.header.frame_id = frame
    m.child_frame_id = 'base_link'
    m.pose.pose.position.x, m.pose.pose.position.y = float(pose[0]), float(pose[1])
    m.pose.pose.orientation.z = math.sin(pose[2] / 2.0)
    m.pose.pose.orientation.w = math.cos(pose[2] / 2.0)
    cov = np.zeros((6, 6))
    if cov3 is not None:
        cov[np.ix_([0, 1, 5], [0, 1, 5])] = cov3
    m.pose.covariance = [float(v) for v in cov.reshape(-1)]
    return m


def map_msg(t, landmarks):
    arr = LandmarkArray()
    arr.header.stamp = stamp(t)
    arr.header.frame_id = 'map'
    for mid, (xy, cov) in sorted(landmarks.items()):
        lm = Landmark()
        lm.id = mid
        lm.position.x, lm.position.y = float(xy[0]), float(xy[1])
        lm.covariance = [float(v) for v in np.asarray(cov).reshape(-1)]
        lm.observations = 5
        arr.landmarks.append(lm)
    return arr


def truth_markers_msg(t, markers, ns_prefix='truth'):
    arr = MarkerArray()
    for mid, xyz in sorted(markers.items()):
        for ns, kind in ((ns_prefix, Marker.CUBE), (ns_prefix + '_labels',
                                                    Marker.TEXT_VIEW_FACING)):
            m = Marker()
            m.header.stamp = stamp(t)
            m.header.frame_id = 'map'
            m.ns, m.id, m.type = ns, mid, kind
            m.pose.position.x, m.pose.position.y, m.pose.position.z = xyz
            m.pose.position.x += 0.0 if kind == Marker.CUBE else 9.0   # labels elsewhere
            m.pose.orientation.w = 1.0
            arr.markers.append(m)
    return arr


def synthetic_run(seed=0):
    """Truth at 50 Hz on a loop; a drifting odometry; an EKF estimate near the truth."""
    rng = np.random.RandomState(seed)
    t = 0.02 * np.arange(1001)                                  # 20 s
    truth = np.column_stack([1.4 + 0.8 * np.sin(0.3 * t), 1.4 - 0.8 * np.cos(0.3 * t),
                             wrap_angle(0.3 * t)])
    odom = truth.copy()
    odom[:, 0] += 0.01 * t
    odom[:, 1] -= 0.004 * t ** 1.5
    odom[:, 2] = wrap_angle(truth[:, 2] + 0.01 * t)
    odom_cov = np.array([np.diag([1e-4 + 1e-4 * s, 1e-4 + 1e-4 * s, 1e-5 + 1e-5 * s])
                         for s in t])
    est_cov = np.tile(np.diag([4e-4, 4e-4, 1e-4]), (t.size, 1, 1))
    est = truth + np.einsum('nij,nj->ni', np.linalg.cholesky(est_cov), rng.randn(t.size, 3))
    est[:, 2] = wrap_angle(est[:, 2])
    true_map = evaluation.world_marker_map(WORLD)
    est_map = {}
    for mid in (20, 17, 19):                                   # 18, 21, 22 never seen
        est_map[mid] = (true_map[mid][:2] + rng.randn(2) * 0.02, np.diag([4e-4, 9e-4]))
    est_map[30] = (np.array([5.0, 5.0]), np.eye(2) * 1e-3)     # a false landmark
    return dict(t=t, truth=truth, odom=odom, odom_cov=odom_cov, est=est, est_cov=est_cov,
                true_map=true_map, est_map=est_map)


def write_run_bag(path, run, with_truth_markers=False, with_truth=True, ns_prefix='truth'):
    with rosbag.Bag(path, 'w') as bag:
        if with_truth_markers:
            bag.write('/ground_truth/markers', truth_markers_msg(0.0, run['true_map'],
                                                                 ns_prefix), stamp(0.0))
        for k, tk in enumerate(run['t']):
            if with_truth:
                bag.write('/odom', odom_msg(tk, run['truth'][k]), stamp(tk))
            bag.write('/odomNoise', odom_msg(tk, run['odom'][k], run['odom_cov'][k],
                                             'odom_noise'), stamp(tk))
            if k == 300:       # a late pose with an older stamp: sorted in before sample 299
                bag.write('/turtlebotEKF/pose', odom_msg(run['t'][299] - 0.001, LATE_POSE,
                                                         run['est_cov'][k], 'map'), stamp(tk))
            if k == 600:       # a first, wrong, pose at the same stamp: the last one wins
                bag.write('/turtlebotEKF/pose', odom_msg(tk, [50.0, 50.0, 0.0],
                                                         run['est_cov'][k], 'map'), stamp(tk))
            bag.write('/turtlebotEKF/pose', odom_msg(tk, run['est'][k], run['est_cov'][k],
                                                     'map'), stamp(tk))
            if k == 500:       # an earlier map: the last one must win
                bag.write('/turtlebotEKF/map', map_msg(tk, {20: ([0.0, 0.0], np.eye(2))}),
                          stamp(tk))
        bag.write('/turtlebotEKF/map', map_msg(run['t'][-1], run['est_map']),
                  stamp(run['t'][-1]))


@pytest.fixture(scope='module')
def run_and_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp('evaluate_bag')
    run = synthetic_run()
    path = str(d / 'run.bag')
    write_run_bag(path, run)
    return run, path, d


def test_evaluate_bag_numbers_files_and_plot(run_and_bag):
    run, path, d = run_and_bag
    out = str(d / 'out')
    report = evaluate.evaluate_bag(path, world=WORLD, out_dir=out)
    est, odo = report['trajectories']['estimate'], report['trajectories']['odom']
    # the late pose is a sample of its own, sorted in; the duplicate stamp kept its last
    # pose; the numbers equal metrics' on the same arrays
    t_est = np.concatenate([run['t'][:299], [run['t'][299] - 0.001], run['t'][299:]])
    p_est = np.concatenate([run['est'][:299], [LATE_POSE], run['est'][299:]])
    c_est = np.concatenate([run['est_cov'][:299], [run['est_cov'][300]], run['est_cov'][299:]])
    direct = metrics.evaluate_trajectory(t_est, p_est, run['t'], run['truth'], c_est)
    assert est['n_associated'] == run['t'].size + 1
    for key in ('ate_raw', 'ate_aligned'):
        assert est[key]['rmse'] == pytest.approx(direct[key]['rmse'], rel=1e-6)
    assert est['rpe_time']['trans']['rmse'] == pytest.approx(
        direct['rpe_time']['trans']['rmse'], rel=1e-6)
    assert est['nees']['mean'] == pytest.approx(direct['nees']['mean'], rel=1e-6)
    # the odometry drifts: worse than the estimate, and its NEES is computed from its own
    # covariance
    direct_o = metrics.evaluate_trajectory(run['t'], run['odom'], run['t'], run['truth'],
                                           run['odom_cov'])
    assert odo['ate_raw']['rmse'] == pytest.approx(direct_o['ate_raw']['rmse'], rel=1e-6)
    assert odo['heading_raw']['rms'] == pytest.approx(direct_o['heading_raw']['rms'], rel=1e-6)
    assert odo['nees']['mean'] == pytest.approx(direct_o['nees']['mean'], rel=1e-6)
    assert odo['ate_raw']['rmse'] > 2.0 * est['ate_raw']['rmse']
    assert est['ate_raw']['max'] < 5.0                          # (50, 50) was dropped
    # the map: the last LandmarkArray, against the world file
    m = report['map']
    assert m['matched'] == [17, 19, 20] and m['missing'] == [18, 21, 22] and m['extra'] == [30]
    errs = [np.hypot(*(run['est_map'][i][0] - run['true_map'][i][:2])) for i in (17, 19, 20)]
    assert m['rmse_raw'] == pytest.approx(np.sqrt(np.mean(np.square(errs))), rel=1e-9)
    assert m['source'].startswith('world ')
    # the files
    names = sorted(os.listdir(out))
    assert names == ['plot.png', 'report.json', 'trajectory_estimate.tum',
                     'trajectory_odom.tum', 'trajectory_truth.tum']
    with open(os.path.join(out, 'report.json')) as f:
        loaded = json.load(f, parse_constant=lambda c: pytest.fail('non-JSON constant ' + c))
    assert loaded['trajectories']['estimate']['ate_raw']['rmse'] == pytest.approx(
        est['ate_raw']['rmse'])
    t_tum, p_tum = tum.read_tum(os.path.join(out, 'trajectory_truth.tum'))
    assert np.allclose(t_tum - T0, run['t'], atol=1e-6)
    assert np.allclose(p_tum[:, :2], run['truth'][:, :2], atol=1e-8)
    with open(os.path.join(out, 'plot.png'), 'rb') as f:
        png = f.read()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 20000
    table = outputs.format_table(report)
    assert 'ATE SE(2)-aligned RMSE (m)' in table and 'map: 3 of 6 true markers' in table


@pytest.mark.parametrize('ns_prefix', ['truth', 'world'])
def test_truth_markers_topic_is_used_when_present(tmp_path, ns_prefix):
    run = synthetic_run(1)
    path = str(tmp_path / 'with_markers.bag')
    write_run_bag(path, run, with_truth_markers=True, ns_prefix=ns_prefix)
    report = evaluate.evaluate_bag(path)                     # default /ground_truth/markers
    assert report['map']['source'] == 'topic /ground_truth/markers'
    assert report['map']['missing'] == [18, 21, 22]
    assert report['map']['rmse_raw'] < 0.1                     # text labels were ignored
    explicit = evaluate.evaluate_bag(path, truth_map_topic='/turtlebotEKF/map',
                                     out_dir=str(tmp_path / 'out'))   # plotted too
    assert explicit['map']['rmse_raw'] == 0.0 and explicit['map']['extra'] == []
    assert os.path.getsize(explicit['outputs']['plot']) > 20000


def test_missing_truth_is_a_clear_error(tmp_path):
    path = str(tmp_path / 'no_truth.bag')
    write_run_bag(path, synthetic_run(2), with_truth=False)
    with pytest.raises(evaluate.EvaluationError, match='no ground truth on /odom'):
        evaluate.evaluate_bag(path, world=WORLD)


def test_cli_json_and_exit_status(run_and_bag):
    run, path, d = run_and_bag
    script = os.path.join(ROOT, 'scripts', 'evaluate')
    out = str(d / 'cli')
    r = subprocess.run([sys.executable, script, path, '--world', WORLD, '--out', out,
                        '--json', '--no-plot'], stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, universal_newlines=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep['map']['matched'] == [17, 19, 20]
    assert sorted(os.listdir(out)) == ['report.json', 'trajectory_estimate.tum',
                                       'trajectory_odom.tum', 'trajectory_truth.tum']
    r = subprocess.run([sys.executable, script, path, '--truth-topic', '/nope'],
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       universal_newlines=True, timeout=120)
    assert r.returncode == 2 and 'no ground truth on /nope' in r.stderr
    r = subprocess.run([sys.executable, script, path], stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, universal_newlines=True, timeout=120)
    assert r.returncode == 0 and 'NEES mean [95 % band]' in r.stdout
    assert 'no true marker map' in r.stdout
