#!/usr/bin/env python3
"""rostest checker of the corrector node (dataGetter.py, node ``ar_marker_corrector``).

Started by ``test/corrector.test`` next to ``launch/dataGetter.launch``, without any camera
mount in tf. The checker

1. sends detections while tf has no ``base_link -> camera_aruco``: the node must drop those
   frames (nothing on /correctedPosition) and say so in a throttled warning;
2. then publishes the mount itself (``tf2_ros.StaticTransformBroadcaster``) and waits for the
   node to recover;
3. sends frames with known content and compares every output field with an independent
   computation of the SPEC formulas (poly23 correction, poly2 std devs, rotation of
   ``diag(σ²)`` by the mount, translation) — the Figure 9.7 vector to 1e-9 m;
4. checks the gates (unknown ids, out of range, NaN, behind the camera) inside frames that
   also hold valid markers, and that the node is still alive;
5. sends a frame of 10,000 markers (cut to ``~max_markers_per_frame`` = 100), a detection at
   x = 1e9 (implausible), a frame stamped 1e6 s ahead of the clock (refused), each followed by
   a good frame that must come out right; the non-empty outputs are numbered 1, 2, ... in
   their points' ``header.seq``.

Everything here is computed from the SPEC's numbers; nothing is imported from the package
but its messages.
"""
import math
import sys
import threading
import time
import unittest

import numpy as np
import rosnode
import rospy
import rostest
import tf2_ros
from geometry_msgs.msg import TransformStamped
from rosgraph_msgs.msg import Log
from visualization_msgs.msg import Marker, MarkerArray

from ar_markers_correction.msg import PointArray
from rostest_helpers import wait_for_publisher_connections, wait_for_subscriber_on_node

NODE = '/ar_marker_corrector'
# SPEC "Corrector node"
POLY_X = [-0.01141, 1.036, 0.01859, 0.003187, -0.04202, -0.00806, -0.00182, 0.00473, 0.001254]
POLY_Z = [0.01062, 0.0008652, 0.9775, -0.007451, -0.0006507, -0.01042, -0.003513, 0.0001064,
          0.0003376]
POLY_X_DEV = [-0.0016, 0.00828, 0.0]
POLY_Z_DEV = [0.0009857, 0.006637, 0.0]
SIGMA_Y = 0.01
SIGMA_FLOOR = 0.001        # config/calibration_thesis.yaml sigma_floor (SPEC: "clamp to a floor")
MAX_RANGE = 4.5
FIG_9_7_RAW = (0.07983572036027908, -0.019748251885175705, 3.1474907398223877)
FIG_9_7_CORRECTED = (0.08223086916809581, -0.019748251885175705, 2.9944629432260492)

# The mount: camera origin at (0.1, 0, 0.2) in base_link, the optical rotation (yaw -90°,
# roll -90°: optical z forward = base x) with the camera tilted by 0.2 rad about its own
# x axis (looking slightly down), so that the rotated covariance is not a permutation.
MOUNT_T = np.array([0.1, 0.0, 0.2])
MOUNT_YAW, MOUNT_PITCH, MOUNT_ROLL = -math.pi / 2, 0.0, -math.pi / 2 - 0.2


def poly23(p, x, y):
    return (p[0] + p[1] * x + p[2] * y + p[3] * x ** 2 + p[4] * x * y + p[5] * y ** 2
            + p[6] * x ** 2 * y + p[7] * x * y ** 2 + p[8] * y ** 3)


def poly2(p, v):
    return p[0] * v ** 2 + p[1] * v + p[2]


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_mul(a, b):
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def axis_quat(axis, a):
    v = [0.0, 0.0, 0.0]
    v[axis] = math.sin(a / 2.0)
    return (v[0], v[1], v[2], math.cos(a / 2.0))


# R = Rz(yaw) Ry(pitch) Rx(roll), the static_transform_publisher convention
MOUNT_R = rot_z(MOUNT_YAW).dot(rot_y(MOUNT_PITCH)).dot(rot_x(MOUNT_ROLL))
MOUNT_Q = quat_mul(quat_mul(axis_quat(2, MOUNT_YAW), axis_quat(1, MOUNT_PITCH)),
                   axis_quat(0, MOUNT_ROLL))


def expected(raw):
    """(corrected position in base_link, per-axis std dev in base_link) of a camera point."""
    x, y, z = raw
    xc, yc, zc = poly23(POLY_X, x, z), y, poly23(POLY_Z, x, z)
    sigma = np.array([max(poly2(POLY_X_DEV, abs(xc)), SIGMA_FLOOR), SIGMA_Y,
                      max(poly2(POLY_Z_DEV, abs(zc)), SIGMA_FLOOR)])
    cov = MOUNT_R.dot(np.diag(sigma ** 2)).dot(MOUNT_R.T)
    return MOUNT_R.dot([xc, yc, zc]) + MOUNT_T, np.sqrt(np.diag(cov)), zc


def marker(mid, pos, stamp):
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = 'camera_color_optical_frame'   # ignored: ~use_message_frame is false
    m.id = mid
    m.pose.position.x, m.pose.position.y, m.pose.position.z = pos
    m.pose.orientation.w = 1.0
    return m


class TestCorrectorNode(unittest.TestCase):

    def setUp(self):
        self.lock = threading.Lock()
        self.outputs = []          # (receive wall time, PointArray)
        self.logs = []
        self.sub = rospy.Subscriber('/correctedPosition', PointArray, self._on_out,
                                    queue_size=100)
        self.rosout = rospy.Subscriber('/rosout', Log, self._on_log, queue_size=100)
        self.pub = rospy.Publisher('/ar_detector/ar_markers', MarkerArray, queue_size=100)
        wait_for_publisher_connections(self.pub)
        wait_for_subscriber_on_node(NODE, '/correctedPosition')
        wait_for_subscriber_on_node(NODE, '/rosout')   # the no-tf warning must reach us

    def _on_out(self, msg):
        with self.lock:
            self.outputs.append((time.time(), msg))

    def _on_log(self, msg):
        if msg.name == NODE:
            with self.lock:
                self.logs.append(msg)

    def _wait(self, cond, timeout, what):
        end = time.time() + timeout
        while time.time() < end and not rospy.is_shutdown():
            if cond():
                return
            time.sleep(0.02)
        self.fail('timed out after %.0f s waiting for %s' % (timeout, what))

    def _send(self, markers_of_stamp):
        stamp = rospy.Time.now()
        msg = MarkerArray()
        msg.markers = [marker(mid, pos, stamp) for mid, pos in markers_of_stamp]
        self.pub.publish(msg)
        return stamp

    def _output_at(self, stamp, timeout=5.0):
        def find():
            with self.lock:
                for _, out in self.outputs:
                    if out.points and out.points[0].position.header.stamp == stamp:
                        return out
            return None
        self._wait(lambda: find() is not None, timeout, 'the output of the frame at %.3f s'
                   % stamp.to_sec())
        return find()

    def test_corrector(self):
        # -- the checker's own arithmetic reproduces the SPEC's regression vector ---------
        x, y, z = FIG_9_7_RAW
        self.assertAlmostEqual(poly23(POLY_X, x, z), FIG_9_7_CORRECTED[0], delta=1e-12)
        self.assertAlmostEqual(poly23(POLY_Z, x, z), FIG_9_7_CORRECTED[2], delta=1e-12)
        # the quaternion sent to tf and the matrix used here are the same rotation
        qx, qy, qz, qw = MOUNT_Q
        Rq = np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw),
                        2 * (qx * qz + qy * qw)],
                       [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz),
                        2 * (qy * qz - qx * qw)],
                       [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw),
                        1 - 2 * (qx * qx + qy * qy)]])
        np.testing.assert_allclose(Rq, MOUNT_R, atol=1e-15)
        # optical z (forward) is about base x, optical x (right) is base -y
        self.assertGreater(MOUNT_R[0, 2], 0.97)
        self.assertAlmostEqual(MOUNT_R[1, 0], -1.0, delta=1e-12)

        # -- 1. no tf yet: frames dropped, a throttled warning ----------------------------
        valid = [(16, FIG_9_7_RAW)]
        t0 = time.time()
        for _ in range(12):                          # 1.2 s at 10 Hz, tf_timeout 0.2 s each
            self._send(valid)
            time.sleep(0.1)
        time.sleep(0.5)
        with self.lock:
            before_tf = list(self.outputs)
            warnings = [entry for entry in self.logs
                        if entry.level == Log.WARN and 'no_transform' in entry.msg]
        self.assertEqual(before_tf, [], 'published while base_link -> camera_aruco was unknown')
        self.assertGreaterEqual(len(warnings), 1, 'no warning about the missing transform')
        self.assertLessEqual(len(warnings), 2, 'the missing-tf warning is not throttled: %d lines'
                             % len(warnings))
        rospy.loginfo('check_corrector: %d no-tf warning(s) in %.1f s, e.g. %r',
                      len(warnings), time.time() - t0, warnings[0].msg)

        # -- 2. the mount appears: the node recovers --------------------------------------
        tf = TransformStamped()
        tf.header.stamp = rospy.Time.now()
        tf.header.frame_id = 'base_link'
        tf.child_frame_id = 'camera_aruco'
        tf.transform.translation.x, tf.transform.translation.y, tf.transform.translation.z = MOUNT_T
        r = tf.transform.rotation
        r.x, r.y, r.z, r.w = MOUNT_Q
        self.broadcaster = tf2_ros.StaticTransformBroadcaster()
        self.broadcaster.sendTransform(tf)
        t_tf = time.time()
        end = t_tf + 10.0
        while time.time() < end:
            with self.lock:
                if self.outputs:
                    break
            self._send(valid)
            time.sleep(0.1)
        with self.lock:
            self.assertTrue(self.outputs, 'no output 10 s after the mount was published')
            rospy.loginfo('check_corrector: first output %.2f s after the tf',
                          self.outputs[0][0] - t_tf)
        time.sleep(0.5)    # let frames queued in the node drain

        # -- 3. a frame of valid and rejected markers -------------------------------------
        cases = [
            (16, FIG_9_7_RAW, True),                        # SPEC Figure 9.7
            (5, FIG_9_7_RAW, False),                        # id not accepted
            (24, (0.3, 0.0, 2.0), False),                   # Gazebo world id, not accepted
            (17, (0.0, 0.05, 5.0), False),                  # corrected z 4.68 > 4.5
            (21, (-0.4, 0.05, 4.6), True),                  # corrected z 4.31 <= 4.5
            (18, (float('nan'), 0.0, 2.0), False),          # NaN
            (22, (0.2, float('inf'), 2.0), False),          # inf
            (19, (0.3, 0.0, -1.0), False),                  # behind the camera
            (23, (0.1, 0.0, 0.0), False),                   # at the camera plane
            (20, (1.2, 0.1, 2.1), True),                    # σx above the floor
        ]
        self.assertGreater(expected((0.0, 0.05, 5.0))[2], MAX_RANGE)
        self.assertLessEqual(expected((-0.4, 0.05, 4.6))[2], MAX_RANGE)
        stamp = self._send([(mid, pos) for mid, pos, _ in cases])
        out = self._output_at(stamp)
        want = [(mid, pos) for mid, pos, ok in cases if ok]
        self.assertEqual([p.id for p in out.points], [mid for mid, _ in want],
                         'accepted ids (in input order)')
        worst_p = worst_s = 0.0
        for p, (mid, raw) in zip(out.points, want):
            pos, dev, _ = expected(raw)
            got_p = np.array([p.position.point.x, p.position.point.y, p.position.point.z])
            got_s = np.array([p.deviation.point.x, p.deviation.point.y, p.deviation.point.z])
            for field in (p.position, p.deviation):
                self.assertEqual(field.header.frame_id, 'base_link')
                self.assertEqual(field.header.stamp, stamp)
            np.testing.assert_allclose(got_p, pos, rtol=0, atol=1e-9,
                                       err_msg='position of marker %d' % mid)
            np.testing.assert_allclose(got_s, dev, rtol=0, atol=1e-12,
                                       err_msg='deviation of marker %d' % mid)
            self.assertTrue(np.all(got_s > 0))
            worst_p = max(worst_p, float(np.max(np.abs(got_p - pos))))
            worst_s = max(worst_s, float(np.max(np.abs(got_s - dev))))
            rospy.loginfo('check_corrector: id %d base_link position %s deviation %s',
                          mid, np.round(got_p, 6), np.round(got_s, 6))
        fig = out.points[0]
        rospy.loginfo('check_corrector: Figure 9.7 marker in base_link (%.15f, %.15f, %.15f); '
                      'largest error position %.2e m, deviation %.2e m', fig.position.point.x,
                      fig.position.point.y, fig.position.point.z, worst_p, worst_s)

        # -- 4. a frame with nothing acceptable: an empty PointArray, no crash -----------
        n_before = len(self.outputs)
        self._send([(5, FIG_9_7_RAW), (18, (float('nan'),) * 3), (19, (0.0, 0.0, -2.0))])
        self._wait(lambda: len(self.outputs) > n_before, 5.0, 'the empty output frame')
        with self.lock:
            self.assertEqual(self.outputs[n_before][1].points, [])

        # -- 5. still alive and still right ----------------------------------------------
        self.assertTrue(rosnode.rosnode_ping(NODE, max_count=1, verbose=False),
                        '%s does not answer a ping' % NODE)
        stamp = self._send([(16, FIG_9_7_RAW)])
        out = self._output_at(stamp)
        got = np.array([out.points[0].position.point.x, out.points[0].position.point.y,
                        out.points[0].position.point.z])
        np.testing.assert_allclose(got, expected(FIG_9_7_RAW)[0], rtol=0, atol=1e-9)
        self._check_bad_frames()
        with self.lock:
            errors = [entry.msg for entry in self.logs if entry.level >= Log.ERROR]
            seqs = [out.points[0].position.header.seq for _, out in self.outputs if out.points]
        self.assertEqual(errors, [], 'the node logged errors')
        self.assertEqual(seqs, list(range(1, len(seqs) + 1)), 'points header.seq')

    def _check_bad_frames(self):
        stamp = self._send([(16, FIG_9_7_RAW)] * 10000)
        out = self._output_at(stamp, timeout=30.0)
        self.assertEqual(len(out.points), 100, 'the frame is not cut to max_markers_per_frame')
        n_before = len(self.outputs)
        self._send([(16, (1e9, 0.0, 1.0))])
        self._wait(lambda: len(self.outputs) > n_before, 5.0, 'the output of the x = 1e9 frame')
        with self.lock:
            self.assertEqual(self.outputs[n_before][1].points, [], 'x = 1e9 accepted')
        msg = MarkerArray()
        msg.markers = [marker(16, FIG_9_7_RAW, rospy.Time.now() + rospy.Duration(1e6))]
        self.pub.publish(msg)
        for _ in range(2):   # the next good frames are used: no refusal latches
            stamp = self._send([(16, FIG_9_7_RAW)])
            out = self._output_at(stamp)
            got = np.array([out.points[0].position.point.x, out.points[0].position.point.y,
                            out.points[0].position.point.z])
            np.testing.assert_allclose(got, expected(FIG_9_7_RAW)[0], rtol=0, atol=1e-9)
        with self.lock:
            future = [o for _, o in self.outputs if o.points and
                      o.points[0].position.header.stamp.to_sec() > time.time() + 1e5]
        self.assertEqual(future, [], 'the frame 1e6 s ahead of the clock was published')


if __name__ == '__main__':
    rospy.init_node('check_corrector')
    rostest.rosrun('ar_markers_correction', 'check_corrector', TestCorrectorNode, sys.argv)
