"""Live replays through corrector.launch: the offline runner agrees with them, and the EKF
node's map survives a restart.

A 40 s simulated run of cirs_real is replayed live (private roscore, rosbag play --clock at
2x, the real nodes) and run offline (offline.run_bag, the same cores in stamp order). Live,
messages reach the nodes in arrival order with latency, so the two are not bit-identical; the
stated tolerance: the two estimates' positions differ by less than 2 cm RMS (5 cm at worst),
their ATEs against the truth by less than 1 cm, and the final maps by less than 2 cm per
landmark. The noisy odometry must be identical (same seed, no message lost).

Skipped when ROS (rosbag, roslaunch, the built package) is not available.
"""
import shutil
import subprocess

import numpy as np
import pytest

rosbag = pytest.importorskip('rosbag')
pytest.importorskip('ar_markers_correction.msg')
if shutil.which('roslaunch') is None or subprocess.call(
        ['rospack', 'find', 'ar_markers_correction'], stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL) != 0:
    pytest.skip('the catkin workspace is not sourced', allow_module_level=True)

from ar_markers_correction.datasets import bundled  # noqa: E402
from ar_markers_correction.sim import simulator  # noqa: E402
from ar_markers_correction.sim.world import load_world  # noqa: E402
from ar_markers_correction.tools.offline import run_bag  # noqa: E402
from ar_markers_correction.tools.replay import replay  # noqa: E402
from ar_markers_correction.tools.sim_bag import mount_args, write_bag  # noqa: E402


def poses(bag, topic):
    t, p = [], []
    with rosbag.Bag(bag) as b:
        for _, m, _ in b.read_messages([topic]):
            t.append(m.header.stamp.to_sec())
            p.append((m.pose.pose.position.x, m.pose.pose.position.y))
    return np.array(t), np.array(p)


def last_map(bag):
    out = {}
    with rosbag.Bag(bag) as b:
        for _, m, _ in b.read_messages(['/turtlebotEKF/map']):
            out = dict((lm.id, np.array([lm.position.x, lm.position.y])) for lm in m.landmarks)
    return out


def ate(t, p, tt, pt):
    x = np.interp(t, tt, pt[:, 0])
    y = np.interp(t, tt, pt[:, 1])
    return float(np.sqrt(np.mean((p[:, 0] - x) ** 2 + (p[:, 1] - y) ** 2)))


def test_offline_agrees_with_live_replay(tmp_path):
    world = load_world(bundled.path('config/worlds/cirs_real.yaml'))
    sim = simulator.simulate(world, seed=5, duration=40.0)
    in_bag = str(tmp_path / 'in.bag')
    write_bag(sim, in_bag)
    calib = bundled.path('config/calibration_thesis.yaml')
    ekf_yaml = bundled.path(bundled.EKF_SIM_PARAMS)
    live_bag, off_bag = str(tmp_path / 'live.bag'), str(tmp_path / 'offline.bag')
    args = dict(mount_args(sim), seed=7, calibration_file=calib, ekf_params=ekf_yaml)
    replay(in_bag, live_bag, args, rate=2.0, log_dir=str(tmp_path))
    run_bag(in_bag, off_bag, seed=7, calibration_file=calib, mount_args=mount_args(sim),
            ekf_params=bundled.ekf_sim_params())

    # the same noisy odometry, message for message
    tn_l, pn_l = poses(live_bag, '/odomNoise')
    tn_o, pn_o = poses(off_bag, '/odomNoise')
    assert len(tn_l) == len(tn_o) == len(sim.t)
    assert np.allclose(pn_l, pn_o, atol=1e-12)

    tt, pt = poses(off_bag, '/odom')
    tl, pl = poses(live_bag, '/turtlebotEKF/pose')
    to, po = poses(off_bag, '/turtlebotEKF/pose')
    # live publishes twice at an image's odometry stamp (before / after the update): take
    # the last message of each stamp, as the evaluation does
    keep = np.append(tl[1:] != tl[:-1], True)
    tl, pl = tl[keep], pl[keep]
    common, il, io = np.intersect1d(tl, to, return_indices=True)
    assert len(common) > 0.95 * len(to)
    d = np.linalg.norm(pl[il] - po[io], axis=1)
    assert np.sqrt(np.mean(d ** 2)) < 0.02, (np.sqrt(np.mean(d ** 2)), d.max())
    assert d.max() < 0.05, d.max()
    assert abs(ate(tl, pl, tt, pt) - ate(to, po, tt, pt)) < 0.01
    # each node reports its counters on /diagnostics
    status = {}
    with rosbag.Bag(live_bag) as b:
        for _, m, _ in b.read_messages(['/diagnostics']):
            for st in m.status:
                status[st.name] = dict((kv.key, kv.value) for kv in st.values)
    assert set(status) >= {'turtlebotEKF: counters', 'ar_marker_corrector: counters',
                           'odomNoise: counters'}, sorted(status)
    assert int(status['turtlebotEKF: counters']['updates']) > 50
    assert int(status['odomNoise: counters']['seed']) == 7
    ml, mo = last_map(live_bag), last_map(off_bag)
    assert sorted(ml) == sorted(mo) and len(mo) >= 4
    for i in mo:
        assert np.linalg.norm(ml[i] - mo[i]) < 0.02, (i, ml[i], mo[i])


def test_the_node_saves_its_map_and_starts_from_it(tmp_path):
    """~map_file: the map is on disk after the run; a second start begins on it."""
    from ar_markers_correction.core.map_file import load_map
    world = load_world(bundled.path('config/worlds/cirs_real.yaml'))
    # 40 s: offline this run maps 5 landmarks (18-22); at 25 s it maps 4, and a loaded CI
    # machine that dropped the few late frames of landmark 18 left 3 (< 4) live
    sim = simulator.simulate(world, seed=6, duration=40.0)
    in_bag = str(tmp_path / 'in.bag')
    write_bag(sim, in_bag)
    map_path = str(tmp_path / 'saved' / 'map.yaml')
    args = dict(mount_args(sim), seed=8, map_file=map_path,
                ekf_params=bundled.path(bundled.EKF_SIM_PARAMS))
    first = str(tmp_path / 'first.bag')
    replay(in_bag, first, args, rate=2.0, log_dir=str(tmp_path))
    saved, _ = load_map(map_path)
    published = last_map(first)
    assert len(saved) >= 4 and sorted(saved) == sorted(published)
    for i in saved:
        assert np.linalg.norm(saved[i][0] - published[i]) < 1e-6
    second = str(tmp_path / 'second.bag')
    replay(in_bag, second, args, rate=2.0, log_dir=str(tmp_path))
    with open(str(tmp_path / 'launch.log')) as f:
        log = f.read()
    assert 'starting on the %d landmarks of %s' % (len(saved), map_path) in log
    assert 'landmarks_added=0' in log
    # the first map message of the second run already has every saved landmark
    with rosbag.Bag(second) as b:
        for _, m, _ in b.read_messages(['/turtlebotEKF/map']):
            assert sorted(lm.id for lm in m.landmarks) == sorted(saved)
            break
