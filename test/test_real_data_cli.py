"""The real-data path by the command line (issue 15): ``run_offline --config config/mrclam.yaml``
then ``evaluate`` on the first minutes of MRCLAM Dataset 7 robot 1 give the Python API's
figures; the output carries the Vicon truth, evaluate takes it (and warns when the truth is the
EKF's own odometry), the map is written when it changes, and a config file is checked.

Skipped without the dataset (../shared/data/mrclam) or the built messages.
"""
import json
import os

import numpy as np
import pytest

rosbag = pytest.importorskip('rosbag')
pytest.importorskip('ar_markers_correction.msg')

from ar_markers_correction.datasets import mrclam  # noqa: E402
from ar_markers_correction.evaluation.evaluation import evaluate_run  # noqa: E402
from ar_markers_correction.tools import evaluate, mrclam_bag, offline, run_offline  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = mrclam.find_dataset(dirs=mrclam.DATASET_DIRS + (
    os.path.join(ROOT, '..', 'shared', 'data', 'mrclam'),))
CONFIG = os.path.join(ROOT, 'config', 'mrclam.yaml')
pytestmark = pytest.mark.skipif(DATA is None, reason='MRCLAM Dataset 7 not found')
ROWS = {'Measurement': 1500, 'Odometry': 6000, 'Groundtruth': 12000}    # the first ~3 min


@pytest.fixture(scope='module')
def in_bag(tmp_path_factory):
    path = str(tmp_path_factory.mktemp('mrclam') / 'robot1.bag')
    mrclam_bag.write_bag(mrclam.convert(DATA, 1, max_rows=ROWS), path)
    return path


@pytest.fixture(scope='module')
def cli_run(in_bag, tmp_path_factory):
    out = str(tmp_path_factory.mktemp('cli') / 'out.bag')
    assert run_offline.main([in_bag, out, '--config', CONFIG]) == 0
    return out


def test_the_cli_gives_the_python_api_figures(in_bag, cli_run, capsys):
    cfg = mrclam.load_config(CONFIG)
    api = offline.run_bag(in_bag, None, **mrclam.runner_args(cfg))
    with rosbag.Bag(cli_run) as b:
        cli_pose = np.array([[m.pose.pose.position.x, m.pose.pose.position.y]
                             for _, m, _ in b.read_messages(['/turtlebotEKF/pose'])])
    assert cli_pose.shape == api['pose'][:, :2].shape and len(cli_pose) > 1000
    assert np.allclose(cli_pose, api['pose'][:, :2], rtol=0, atol=1e-9)
    # evaluate OUT.bag: the Vicon truth carried to the output, taken without being asked
    assert evaluate.main([cli_run, '--json', '--no-plot']) == 0
    printed = capsys.readouterr()
    report = json.loads(printed.out)
    assert report['truth_topic'] == '/ground_truth/odom' and report['truth_warnings'] == []
    assert 'WARNING' not in printed.err
    # the same figure from the input bag's truth and the API's poses
    run = evaluate.load_run(in_bag, truth_topic='/ground_truth/odom', odom_topic='/odom')
    run['estimate'] = dict(run['truth'], t=api['t'], poses=api['pose'],
                           covariances=api['cov'], n_samples=len(api['t']))
    ref = evaluate_run(run)['trajectories']['estimate']['ate_aligned']['rmse']
    got = report['trajectories']['estimate']['ate_aligned']['rmse']
    assert got == pytest.approx(ref, rel=1e-6) and 0.02 < got < 1.0


def test_evaluate_warns_when_the_truth_is_the_ekf_s_own_odometry(cli_run, capsys):
    assert evaluate.main([cli_run, '--truth-topic', '/odom', '--json', '--no-plot']) == 0
    printed = capsys.readouterr()
    assert 'WARNING: the truth topic /odom is the odometry the EKF read' in printed.err
    assert '/ground_truth/odom' in printed.err
    assert json.loads(printed.out)['truth_warnings']


def test_the_map_is_written_when_it_changes_not_per_message(in_bag, cli_run):
    with rosbag.Bag(cli_run) as b:
        maps = [(m.header.stamp.to_sec(), len(m.landmarks))
                for _, m, _ in b.read_messages(['/turtlebotEKF/map'])]
        frames = b.get_message_count('/correctedPosition')
    t = np.array([s for s, _ in maps])
    n = np.array([k for _, k in maps])
    assert len(maps) < 0.5 * frames
    grew = np.nonzero(np.diff(n))[0] + 1
    # every change of the landmark set is written; otherwise at most one per map_period
    # (and the last applied frame's map at the end)
    assert np.all(np.diff(t)[:-1][np.diff(n)[:-1] == 0] >= 0.5 - 1e-9)
    assert len(grew) == len(set(n)) - 1
    final = offline.run_bag(in_bag, None, **mrclam.runner_args(mrclam.load_config(CONFIG)))
    assert n[-1] == len(final['landmarks'])


def test_a_config_with_an_unknown_setting_is_refused(tmp_path, in_bag, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('max_rang: 8.5\n')
    assert run_offline.main([in_bag, str(tmp_path / 'o.bag'), '--config', str(bad)]) == 2
    assert 'unknown setting(s) max_rang' in capsys.readouterr().err


def test_command_line_options_override_the_config(tmp_path):
    args = run_offline.build_parser().parse_args(['a.bag', 'b.bag', '--config', CONFIG,
                                                  '--max-range', '3.0', '--noise-seed', '4'])
    cfg = run_offline.settings(args)
    assert cfg['max_range'] == 3.0 and cfg['noise_seed'] == 4
    assert cfg['noise'] is False and cfg['mount']['cam_x'] == 0.0
    assert cfg['ekf']['odom_delay'] == pytest.approx(0.22)
    assert cfg['accepted_ids'] == list(range(6, 21))


def test_estimate_noise_writes_the_ekf_yaml_and_brings_the_increment_nees_to_3(
        in_bag, tmp_path, capsys):
    import yaml
    from ar_markers_correction.tools import estimate_noise
    out = str(tmp_path / 'noise.yaml')
    assert estimate_noise.main([in_bag, '--config', CONFIG, '--out', out]) == 0
    text = capsys.readouterr().out
    means = dict((line.split()[2], float(line.split()[4].rstrip(',')))
                 for line in text.splitlines() if line.startswith('increment NEES'))
    assert abs(means['estimated'] - 3.0) < abs(means['config'] - 3.0)
    assert 2.0 < means['estimated'] < 4.0
    # what is written is the ML sigma x sqrt(kappa >= 1): one window's NEES no larger
    assert means['written'] <= means['estimated'] + 1e-9
    with open(out) as f:
        ekf = yaml.safe_load(f)['ekf']
    assert ekf['integrator_noise'] == 'velocity' and len(ekf['twist_sigma_linear']) == 3
    assert ekf['twist_sigma_linear'][1] == 0.0 and min(ekf['twist_sigma_constant']) > 0.0


def test_estimate_noise_writes_the_sighting_noise_into_a_config_run_offline_reads(
        in_bag, tmp_path, capsys):
    import yaml
    from ar_markers_correction.calibration.sighting_fit import robust_std
    from ar_markers_correction.core.calibration_model import poly2
    from ar_markers_correction.tools import estimate_noise
    out = str(tmp_path / 'derived.yaml')
    assert estimate_noise.main([in_bag, '--config', CONFIG, '--out', out]) == 0
    text = capsys.readouterr().out
    factor = dict((line.split()[0], float(line.split()[-1])) for line in text.splitlines()
                  if line.startswith('  along') or line.startswith('  across'))
    with open(out) as f:
        derived = yaml.safe_load(f)
    cfg = mrclam.load_config(CONFIG)
    assert derived['max_range'] == cfg['max_range'] and derived['mount'] == cfg['mount']
    assert derived['ekf']['odom_delay'] == cfg['ekf']['odom_delay']
    # independently: the range errors of the sightings at 3-4 m (camera at the robot's
    # origin: range = |(x', z')|), against the truth pose interpolated at each stamp
    evs, truth = mrclam_bag.bag_events(in_bag)
    err = []
    for e in evs:
        if e[0] != 'frame' or not truth['t'][0] <= e[1] <= truth['t'][-1]:
            continue
        p = [np.interp(e[1], truth['t'], truth['pose'][:, k]) for k in (0, 1)]
        for i, x, _, z in e[2]:
            r = np.hypot(x, z)
            if i in truth['landmarks'] and 3.0 <= z < 4.0:
                err.append(r - np.hypot(truth['landmarks'][i][0] - p[0],
                                        truth['landmarks'][i][1] - p[1]))
    sigma = poly2(derived['calibration']['polyZ_dev'], 3.5)
    assert len(err) > 50 and factor['along'] > 1.5       # correlated errors: inflated
    assert sigma / factor['along'] == pytest.approx(robust_std(err), rel=0.3)
    assert min(poly2(derived['calibration']['polyX_dev'], [0.0, 1.0, 2.0])) > 0.0
    # the derived config is a runner config: run_offline --config takes it
    assert run_offline.main([in_bag, str(tmp_path / 'o.bag'), '--config', out]) == 0
