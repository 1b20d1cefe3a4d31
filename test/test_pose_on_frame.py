"""``~pose_on_frame`` of the EKF node, live: the corrected pose goes out when a frame is applied.

On a private roscore (own port, wall clock) two EKF nodes listen to the same inputs: one with
``~pose_on_frame`` (and ``~publish_tf``), one with the default (off). The test drives them in
lock-step: an odometry message at 50 Hz stamps (a robot driving a curve), and every fourth
message a frame of three landmarks (seeded noise) stamped 10 ms *before* that odometry (the
usual live case: the frame arrives after the odometry of its stamp); one frame stamped after
the newest odometry (queued until the next odometry reaches it). The same calls go to an
in-process :class:`EkfSlamPipeline` with the same options.

Asserted: the node with the option publishes, for each frame applied at once, a second
``~pose`` and ``~pose_with_covariance`` with the newest odometry's stamp, equal to the
pipeline's estimate after the frame (to 1e-9), and at least once different from the first pose
of that stamp (so it is the corrected one, not a repeat); the queued frame gets no second pose;
every other pose of both nodes is the pipeline's after that odometry message, the same in both
nodes (the option changes no estimate); the default node publishes one pose per odometry
message; tf gets one ``map -> odom`` per odometry pose (no repeated stamp: tf2 would refuse
it); ``poses_on_frame`` on ``/diagnostics`` counts the second poses.

Skipped when ROS (roscore, the built package) is not available.
"""
import math
import threading
import time

import numpy as np
import pytest

from live_ros import in_child, private_ros, skip_without_ros

skip_without_ros()

from ar_markers_correction.core.pipeline import DEFAULTS, EkfSlamPipeline  # noqa: E402
from ar_markers_correction.core.transforms import quaternion_to_yaw  # noqa: E402
from ar_markers_correction.tools import replay  # noqa: E402

LANDMARKS = {16: (1.6, 0.6), 17: (1.9, -0.5), 18: (2.4, 0.1)}
N_ODOM, DT, V, W = 90, 0.02, 0.2, 0.15
FRAME_EVERY, QUEUED_AT = 4, 62           # odometry messages between frames; the ahead one
COV_INDEX = (0, 1, 5, 6, 7, 11, 30, 31, 35)


@pytest.fixture
def system(tmp_path):
    """A private roscore, the two EKF nodes; stops everything."""
    with private_ros(tmp_path) as (env, start):
        common = ['rosrun', 'ar_markers_correction', 'turtlebotEKF.py', 'odom:=/odom_in']
        start('ekf_on', common + ['__name:=ekf_on', '_pose_on_frame:=true', '_publish_tf:=true',
                                  '_odom_frame:=odom'])
        start('ekf_off', common + ['__name:=ekf_off'])
        assert replay._wait_for_nodes(env, ['/ekf_on', '/ekf_off']), 'no nodes'
        yield


class Recorder(object):
    """The ``(stamp s, x, y, yaw, cov 9)`` of a pose topic's messages, in arrival order."""

    def __init__(self, rospy, topic, cls, pose_of):
        self.items, self.lock, self.pose_of = [], threading.Lock(), pose_of
        self.sub = rospy.Subscriber(topic, cls, self._on, queue_size=500)

    def _on(self, msg):
        p = self.pose_of(msg)
        o = p.pose.orientation
        row = (msg.header.stamp.to_sec(), p.pose.position.x, p.pose.position.y,
               quaternion_to_yaw((o.x, o.y, o.z, o.w)), tuple(p.covariance[i] for i in COV_INDEX))
        with self.lock:
            self.items.append(row)

    def wait(self, count, timeout=10.0):
        t_end = time.time() + timeout
        while time.time() < t_end:
            with self.lock:
                if len(self.items) >= count:
                    return True
            time.sleep(0.002)
        return False


def frame_msg(stamp, pose, rng):
    """A PointArray of the landmarks seen from ``pose`` (base frame, 1 cm noise)."""
    from ar_markers_correction.core.corrector import CorrectedMarker
    from ar_markers_correction.nodes.messages import points_msg
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for mid, (lx, ly) in sorted(LANDMARKS.items()):
        dx, dy = lx - x, ly - y
        bx, by = c * dx + s * dy, -s * dx + c * dy
        noise = rng.normal(0.0, 0.01, 3) * [1.0, 1.0, 0.0]
        out.append(CorrectedMarker(mid, np.array([bx, by, 0.2]) + noise,
                                   np.array([0.02, 0.02, 0.02])))
    return points_msg(stamp, 'base_link', out)


def expected_pose(pipeline):
    pose, cov = pipeline.pose()
    return pose, np.asarray(cov)


def check(row, stamp, pose, cov):
    assert abs(row[0] - stamp) < 1e-9, (row[0], stamp)
    np.testing.assert_allclose(row[1:4], pose, atol=1e-9)
    np.testing.assert_allclose(np.array(row[4]).reshape(3, 3), cov, atol=1e-12)


def test_pose_on_frame_publishes_the_corrected_pose_at_once(system):
    in_child(_pose_on_frame_publishes_the_corrected_pose_at_once)


def connect(rospy):
    """The test's recorders of the nodes' outputs and its publishers, once connected:
    ``(on, on_cov, off, tf_stamps, pub_odom, pub_frame)``."""
    from nav_msgs.msg import Odometry
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from tf2_msgs.msg import TFMessage
    from ar_markers_correction.msg import PointArray
    on = Recorder(rospy, '/ekf_on/pose', Odometry, lambda m: m.pose)
    on_cov = Recorder(rospy, '/ekf_on/pose_with_covariance', PoseWithCovarianceStamped,
                      lambda m: m.pose)
    off = Recorder(rospy, '/ekf_off/pose', Odometry, lambda m: m.pose)
    tf_stamps = []
    tf_sub = rospy.Subscriber('/tf', TFMessage, lambda m: tf_stamps.extend(
        t.header.stamp.to_sec() for t in m.transforms if t.child_frame_id == 'odom'),
        queue_size=500)
    pub_odom = rospy.Publisher('/odom_in', Odometry, queue_size=10)
    pub_frame = rospy.Publisher('/correctedPosition', PointArray, queue_size=10)
    deadline = time.time() + 15.0
    while (pub_odom.get_num_connections() < 2 or pub_frame.get_num_connections() < 2
           or tf_sub.get_num_connections() < 1 or on.sub.get_num_connections() < 1
           or off.sub.get_num_connections() < 1) and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    return on, on_cov, off, tf_stamps, pub_odom, pub_frame


def _pose_on_frame_publishes_the_corrected_pose_at_once():
    import rospy
    from ar_markers_correction.nodes.messages import markers_from_points, truth_odometry_msg
    rospy.init_node('pose_on_frame_test', anonymous=True, disable_signals=True)
    on, on_cov, off, tf_stamps, pub_odom, pub_frame = connect(rospy)
    pipeline = EkfSlamPipeline(dict(DEFAULTS))
    rng = np.random.RandomState(4)
    t0 = rospy.get_time() - 30.0          # stamps in the past: never ahead of the clock
    truth = np.zeros(3)
    expect_on, expect_off, moved = [], [], 0
    for k in range(N_ODOM):
        stamp = rospy.Time.from_sec(t0 + k * DT)
        msg = truth_odometry_msg(0.0, tuple(truth), (V, W))
        msg.header.stamp = stamp
        pub_odom.publish(msg)
        pipeline.on_odom(stamp.to_sec(), [V, 0.0, W], tuple(truth))
        expect_on.append((stamp.to_sec(),) + expected_pose(pipeline))
        expect_off.append(expect_on[-1])
        assert on.wait(len(expect_on)) and off.wait(len(expect_off)), k
        ahead = k == QUEUED_AT
        if k >= 8 and (k % FRAME_EVERY == 0 or ahead):
            f_stamp = rospy.Time.from_sec(stamp.to_sec() + (0.01 if ahead else -0.01))
            frame = frame_msg(f_stamp, truth + (DT / 2 if ahead else -DT / 2) * np.array(
                [V * math.cos(truth[2]), V * math.sin(truth[2]), W]), rng)
            pub_frame.publish(frame)
            markers = markers_from_points(frame, 'base_link')[0]
            result = pipeline.on_markers(f_stamp.to_sec(), markers)
            assert result.status.value == ('queued' if ahead else 'ok'), result.status
            if not ahead:
                expect_on.append((stamp.to_sec(),) + expected_pose(pipeline))
                assert on.wait(len(expect_on)), 'no corrected pose after frame %d' % k
                moved += np.linalg.norm(expect_on[-1][1][:2] - expect_on[-2][1][:2]) > 1e-6
        truth = truth + DT * np.array([V * math.cos(truth[2]), V * math.sin(truth[2]), W])
    time.sleep(1.0)
    assert len(on.items) == len(expect_on) and len(off.items) == len(expect_off)
    for row, (stamp, pose, cov) in zip(on.items, expect_on):
        check(row, stamp, pose, cov)
    for row, (stamp, pose, cov) in zip(off.items, expect_off):
        check(row, stamp, pose, cov)
    assert on_cov.items == on.items
    n_frames = len(expect_on) - len(expect_off)
    assert n_frames == len(range(8, N_ODOM, FRAME_EVERY)) and moved >= n_frames // 2, moved
    assert pipeline.counters()['updates'] > 0 and pipeline.landmark_count() == 3
    # tf: one map -> odom per odometry pose (+ the first at its own stamp), never repeated
    assert len(tf_stamps) == N_ODOM + 1 and len(set(tf_stamps)) == len(tf_stamps)
    assert poses_on_frame(rospy) == n_frames


def poses_on_frame(rospy, timeout=5.0):
    """``poses_on_frame`` of ``turtlebotEKF: counters`` from ``/ekf_on`` on /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    got = []

    def on(msg):
        for st in msg.status:
            if st.name == 'turtlebotEKF: counters' and st.hardware_id == '/ekf_on':
                got.extend(int(kv.value) for kv in st.values if kv.key == 'poses_on_frame')
    sub = rospy.Subscriber('/diagnostics', DiagnosticArray, on, queue_size=50)
    t_end = time.time() + timeout
    while not got and time.time() < t_end:
        time.sleep(0.05)
    sub.unregister()
    return got[-1] if got else None
