"""The offline runner's cheap writing: the Odometry bytes it packs are genpy's, its bag times
sort as genpy's, and its output bag reads as the message objects would have written it.

* ``nodes.messages.pose_msg_bytes`` / ``noisy_odometry_bytes`` against ``serialize`` of the
  ``pose_msg`` / ``noisy_odometry_msg`` objects of the same seeded values (random poses,
  covariances, twists, stamps, frame names with non-ASCII characters);
* ``tools.offline._BagTime`` orders like ``rospy.Time`` (also against plain times);
* a 20 s simulated run through ``run_bag``: every ``/odom`` record of the output equals the
  input's bytes, and every ``/odomNoise`` and ``/turtlebotEKF/pose`` message deserializes to
  the values the genpy builders give for the same run (checked against a rewrite of the bag
  with the message objects).

Skipped when rosbag or the generated messages are not available (the Python 3.8 venv).
"""
import io

import numpy as np
import pytest

rosbag = pytest.importorskip('rosbag')
pytest.importorskip('ar_markers_correction.msg')
rospy = pytest.importorskip('rospy')

from ar_markers_correction.datasets import bundled  # noqa: E402
from ar_markers_correction.nodes import messages  # noqa: E402
from ar_markers_correction.sim import simulator  # noqa: E402
from ar_markers_correction.sim.world import load_world  # noqa: E402
from ar_markers_correction.tools import offline  # noqa: E402
from ar_markers_correction.tools.sim_bag import mount_args, write_bag  # noqa: E402


def serialized(msg):
    buf = io.BytesIO()
    msg.serialize(buf)
    return buf.getvalue()


def random_cov(rng):
    a = rng.normal(size=(3, 3))
    return a.dot(a.T) * rng.uniform(1e-6, 1.0)


def test_odometry_bytes_are_genpys():
    rng = np.random.default_rng(7)
    for k in range(50):
        stamp = rospy.Time(int(rng.integers(0, 2 ** 31)), int(rng.integers(0, 10 ** 9)))
        frame, child = ('map', 'base_link') if k % 2 else ('odom_noisé', 'bäse')
        pose = rng.normal(size=3) * [10.0, 10.0, 3.0]
        cov, vcov = random_cov(rng), random_cov(rng)
        vel = rng.normal(size=3)
        args = (stamp, frame, child, pose, cov, vel, vcov)
        assert messages.pose_msg_bytes(*args) == serialized(messages.pose_msg(*args))
        twist_cov = list(rng.normal(size=36))
        v, w = np.float64(rng.normal()), float(rng.normal())
        args = (stamp, frame, child, pose, cov, v, w, twist_cov)
        assert messages.noisy_odometry_bytes(*args) == \
            serialized(messages.noisy_odometry_msg(*args))


def test_bag_time_orders_as_rospy_time():
    rng = np.random.default_rng(3)
    times = [rospy.Time(int(s), int(n)) for s, n in zip(rng.integers(0, 5, 40),
                                                        rng.integers(0, 10 ** 9, 40))]
    times += [rospy.Time(2, 0), rospy.Time(2, 0)]
    fast = [offline._BagTime(t.secs, t.nsecs) if k % 2 else offline._BagTime.of(t)
            for k, t in enumerate(times)]
    assert all((f.secs, f.nsecs) == (t.secs, t.nsecs) for f, t in zip(fast, times))
    for a, fa in zip(times, fast):
        for b, fb in zip(times, fast):
            assert (fa < fb, fa <= fb, fa > fb, fa >= fb, fa == fb) == \
                (a < b, a <= b, a > b, a >= b, a == b)
            assert (fa < b, fa >= b, fa == b) == (a < b, a >= b, a == b)
    assert hash(fast[-1]) == hash(times[-1])


def records(path, topic):
    with rosbag.Bag(path) as b:
        return [(t.to_nsec(), rec[1], rec[4]) for _, rec, t in
                b.read_messages([topic], raw=True)]


def test_output_bag_matches_the_message_objects(tmp_path):
    world = load_world(bundled.path('config/worlds/cirs_real.yaml'))
    sim = simulator.simulate(world, seed=4, duration=20.0)
    in_bag, out_bag = str(tmp_path / 'in.bag'), str(tmp_path / 'out.bag')
    write_bag(sim, in_bag)
    kw = dict(seed=5, ekf_params=bundled.ekf_sim_params(), mount_args=mount_args(sim),
              calibration_file=bundled.path('config/calibration_thesis.yaml'))
    offline.run_bag(in_bag, out_bag, **kw)
    src, out = records(in_bag, '/odom'), records(out_bag, '/odom')
    assert len(out) == len(src) > 900
    assert [r[:2] for r in out] == [r[:2] for r in src]
    # the same run written with the genpy builders (the writer before the packed bytes)
    ref_bag = str(tmp_path / 'ref.bag')
    saved = (offline.noisy_odometry_bytes, offline.pose_msg_bytes)
    try:
        offline.noisy_odometry_bytes = lambda *a: serialized(messages.noisy_odometry_msg(*a))
        offline.pose_msg_bytes = lambda *a: serialized(messages.pose_msg(*a))
        offline.run_bag(in_bag, ref_bag, **kw)
    finally:
        offline.noisy_odometry_bytes, offline.pose_msg_bytes = saved
    for topic in ('/odomNoise', '/turtlebotEKF/pose', '/turtlebotEKF/map', '/correctedPosition'):
        got, ref = records(out_bag, topic), records(ref_bag, topic)
        assert len(got) == len(ref) > 0
        assert got == ref
    with rosbag.Bag(out_bag) as b:
        msgs = [m for _, m, _ in b.read_messages(['/turtlebotEKF/pose'])]
    assert msgs[-1].header.frame_id == 'map' and msgs[-1].child_frame_id == 'base_link'
    assert np.isfinite(msgs[-1].pose.covariance).all() and msgs[-1].pose.covariance[14] == 1e-9
