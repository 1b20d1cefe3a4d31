"""The offline runner's cheap reading and writing: the Odometry bytes it packs are genpy's,
its bag writer writes rosbag's file, its reader gives rosbag's input, and its output bag reads
as the message objects would have written it.

* ``nodes.messages.pose_msg_bytes`` / ``noisy_odometry_bytes`` / ``points_msg_bytes`` against
  ``serialize`` of the ``pose_msg`` / ``noisy_odometry_msg`` / ``points_msg`` objects of the
  same seeded values (random poses, covariances, twists, markers, stamps, frame names with
  non-ASCII characters);
* a simulated run through ``run_bag`` with :class:`tools.bag_format.BagWriter` and with
  ``rosbag.Bag`` as the writer: the two output files are equal byte for byte (so ``rosbag
  info``, ``rosbag play`` and every reader see the same topics, messages, stamps and
  connection headers); the input read by ``tools.bag_format`` equals the input read by
  rosbag (order, stamps, fields);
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


def test_points_bytes_are_genpys():
    from ar_markers_correction.core.corrector import CorrectedMarker
    rng = np.random.default_rng(8)
    for k in range(30):
        stamp = rospy.Time(int(rng.integers(0, 2 ** 31)), int(rng.integers(0, 10 ** 9)))
        frame = 'base_link' if k % 2 else 'bäse_fööt'
        corrected = [CorrectedMarker(int(rng.integers(0, 1000)), rng.normal(size=3),
                                     np.abs(rng.normal(size=3))) for _ in range(k % 7)]
        assert messages.points_msg_bytes(stamp, frame, corrected) == \
            serialized(messages.points_msg(stamp, frame, corrected))


def test_the_output_bag_is_rosbags_and_the_input_rosbags(tmp_path):
    world = load_world(bundled.path('config/worlds/cirs_real.yaml'))
    sim = simulator.simulate(world, seed=6, duration=25.0)
    in_bag = str(tmp_path / 'in.bag')
    write_bag(sim, in_bag)
    kw = dict(seed=5, ekf_params=bundled.ekf_sim_params(), mount_args=mount_args(sim),
              calibration_file=bundled.path('config/calibration_thesis.yaml'))
    ours, theirs = str(tmp_path / 'ours.bag'), str(tmp_path / 'rosbag.bag')
    offline.run_bag(in_bag, ours, **kw)
    offline.run_bag(in_bag, theirs, writer=lambda p: rosbag.Bag(p, 'w'), **kw)
    with open(ours, 'rb') as a, open(theirs, 'rb') as b:
        mine, ref = a.read(), b.read()
    assert len(mine) > 100000 and mine == ref
    topics = {'/ground_truth/markers'}
    got = offline._input_messages(in_bag, '/odom', '/ar_detector/ar_markers', topics)
    via = offline._input_messages_rosbag(in_bag, '/odom', '/ar_detector/ar_markers',
                                         topics | {'/odom', '/ar_detector/ar_markers'})
    assert [it[:4] for it in got] == [it[:4] for it in via] and len(got) > 1000
    for a, b in zip(got, via):
        if a[3] == '/odom':
            assert (a[4].stamp, a[4].v, a[4].w, a[4].pose) == (b[4].stamp, b[4].v, b[4].w,
                                                               b[4].pose)
            assert a[4].raw[:3] == b[4].raw[:3]
        else:
            assert serialized(a[4]) == serialized(b[4])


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
    saved = (offline.noisy_odometry_bytes, offline.pose_msg_bytes, offline.points_msg_bytes)
    try:
        offline.noisy_odometry_bytes = lambda *a: serialized(messages.noisy_odometry_msg(*a))
        offline.pose_msg_bytes = lambda *a: serialized(messages.pose_msg(*a))
        offline.points_msg_bytes = lambda *a: serialized(messages.points_msg(*a))
        offline.run_bag(in_bag, ref_bag, **kw)
    finally:
        (offline.noisy_odometry_bytes, offline.pose_msg_bytes,
         offline.points_msg_bytes) = saved
    for topic in ('/odomNoise', '/turtlebotEKF/pose', '/turtlebotEKF/map', '/correctedPosition'):
        got, ref = records(out_bag, topic), records(ref_bag, topic)
        assert len(got) == len(ref) > 0
        assert got == ref
    with rosbag.Bag(out_bag) as b:
        msgs = [m for _, m, _ in b.read_messages(['/turtlebotEKF/pose'])]
    assert msgs[-1].header.frame_id == 'map' and msgs[-1].child_frame_id == 'base_link'
    assert np.isfinite(msgs[-1].pose.covariance).all() and msgs[-1].pose.covariance[14] == 1e-9
