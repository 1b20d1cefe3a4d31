"""``run_offline --smooth`` (offline.run_bag(smooth=True)): the smoothed topics of the output bag.

A 40 s simulated run of cirs_real (seeded) through the offline runner with smoothing: the bag
gets one ``/turtlebotEKF/pose_smoothed`` per ``/turtlebotEKF/pose`` at the same stamps, the
smoothed trajectory is closer to the simulator's truth than the EKF's (ATE), the smoothed map
has the EKF's landmarks, and ``scripts/evaluate``'s loader reads the smoothed topics. Also the
pose stamps with a command delay (``odom_delay``): the odometry stamp + the delay.

Skipped when rosbag or the generated messages are not available (the Python 3.8 venv).
"""
import numpy as np
import pytest

rosbag = pytest.importorskip('rosbag')
pytest.importorskip('ar_markers_correction.msg')

from ar_markers_correction.datasets import bundled  # noqa: E402
from ar_markers_correction.evaluation import evaluation  # noqa: E402
from ar_markers_correction.tools import evaluate  # noqa: E402
from ar_markers_correction.sim import simulator  # noqa: E402
from ar_markers_correction.sim.world import load_world  # noqa: E402
from ar_markers_correction.tools.offline import run_bag  # noqa: E402
from ar_markers_correction.tools.sim_bag import mount_args, write_bag  # noqa: E402


def read(bag, topic):
    t, p = [], []
    with rosbag.Bag(bag) as b:
        for _, m, _ in b.read_messages([topic]):
            t.append(m.header.stamp.to_nsec())
            q = m.pose.pose.orientation
            p.append((m.pose.pose.position.x, m.pose.pose.position.y,
                      np.arctan2(2 * q.w * q.z, 1 - 2 * q.z * q.z)))
    return np.array(t), np.array(p)


def landmark_ids(bag, topic):
    ids = None
    with rosbag.Bag(bag) as b:
        for _, m, _ in b.read_messages([topic]):
            ids = sorted(lm.id for lm in m.landmarks)
    return ids


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory):
    world = load_world(bundled.path('config/worlds/cirs_real.yaml'))
    sim = simulator.simulate(world, seed=5, duration=40.0)
    path = str(tmp_path_factory.mktemp('smooth') / 'in.bag')
    write_bag(sim, path)
    return sim, path


def test_smoothed_topics_stamps_and_accuracy(sim_bag, tmp_path):
    sim, in_bag = sim_bag
    out = str(tmp_path / 'out.bag')
    res = run_bag(in_bag, out, seed=7, calibration_file=bundled.path(
        'config/calibration_thesis.yaml'), mount_args=mount_args(sim),
        ekf_params=bundled.ekf_sim_params(), smooth=True)
    te, pe = read(out, '/turtlebotEKF/pose')
    ts, ps = read(out, '/turtlebotEKF/pose_smoothed')
    assert len(te) == len(sim.t) and np.array_equal(te, ts)
    np.testing.assert_allclose(ps[:, :2], res['smoothed_pose'][:, :2], atol=1e-9)
    # against the simulator's truth at the same stamps
    truth = np.asarray(sim.pose)[:len(te), :2]
    err_e = np.sqrt(np.mean(np.sum((pe[:, :2] - truth) ** 2, axis=1)))
    err_s = np.sqrt(np.mean(np.sum((ps[:, :2] - truth) ** 2, axis=1)))
    assert err_s < err_e, (err_s, err_e)
    assert err_s < 0.05
    assert landmark_ids(out, '/turtlebotEKF/map_smoothed') == landmark_ids(out, '/turtlebotEKF/map')
    # the evaluation reads the smoothed topics (scripts/evaluate --estimate-topic ...)
    run = evaluate.load_run(out, truth_topic='/odom', estimate_topic='/turtlebotEKF/pose_smoothed',
                            map_topic='/turtlebotEKF/map_smoothed',
                            world=bundled.path('config/worlds/cirs_real.yaml'))
    rep = evaluation.evaluate_run(run)
    ate = rep['trajectories']['estimate']['ate_raw']['rmse']
    assert abs(ate - err_s) < 1e-3, (ate, err_s)
    assert rep['map']['rmse_raw'] < 0.05


def test_pose_stamps_carry_the_command_delay(sim_bag, tmp_path):
    sim, in_bag = sim_bag
    out = str(tmp_path / 'delay.bag')
    params = dict(bundled.ekf_sim_params(), odom_delay=0.1)
    res = run_bag(in_bag, out, seed=7, mount_args=mount_args(sim), ekf_params=params)
    to, _ = read(out, '/odom')
    te, _ = read(out, '/turtlebotEKF/pose')
    assert len(te) == len(to)
    np.testing.assert_array_equal(te - to, np.full(len(te), 100000000))
    np.testing.assert_allclose(res['t'], to * 1e-9 + 0.1, rtol=0, atol=1e-6)
