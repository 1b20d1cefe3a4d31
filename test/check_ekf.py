#!/usr/bin/env python3
"""rostest checker of the EKF-SLAM node (turtlebotEKF.py, launch/turtlebotEKF.launch).

Started by ``test/ekf.test`` with the node alone. The checker plays the scripted run of
``ekf_scenario.py`` live — noisy odometry on /odomNoise (σv 0.07 m/s, σw 0.06 rad/s,
seeded), corrected markers on /correctedPosition (PointArray in base_link, with deviations)
— faster than real time but in lock step: a batch of five odometry messages, then the
node's pose for the last of them, then one marker frame, then the node's map for that
frame. Nothing can be lost or reordered, so the run is the same every time.

Checks on the run: the pose (frame map) ends within ``END_TOL_XY`` m and ``END_TOL_YAW`` rad
of the truth and is better than the dead-reckoned noisy odometry (end and RMS); its
covariance is finite, symmetric, positive definite and consistent (NEES); the latched map
lists the six ids within ``LANDMARK_TOL`` m of the truth with positive-definite
covariances; the landmark MarkerArray has a cylinder and an id label per landmark; the path
grows.

Then bad inputs, each followed by a good message whose output must come: inf / NaN twists,
NaN marker positions and deviations, an empty PointArray, markers in the camera frame,
odometry and a marker frame older than what was processed, and a stamp jump back by 10 s
(the node must warn that it resets; pose back to the initial one, path and map emptied).
The node must stay alive (rosnode ping) and every pose it published finite.

Before the bad inputs, the ``~smooth`` service (the node runs with ``smoother:=true``): the
smoothed key poses must be closer to the truth (RMS) than the EKF's poses, start and end at
the run's stamps with no gap over ``~smoother_key_spacing``, and the smoothed map hold the
same landmarks within ``LANDMARK_TOL``.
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
from nav_msgs.msg import Odometry, Path
from std_srvs.srv import Trigger
from rosgraph_msgs.msg import Log
from visualization_msgs.msg import Marker, MarkerArray

from ar_markers_correction.msg import BetterPoints, LandmarkArray, PointArray

import ekf_scenario as sc
from rostest_helpers import (wait_for_publisher_connections, wait_for_subscriber_on_node,
                             wait_until)

NODE = '/turtlebotEKF'
SEED = 0
END_TOL_XY = 0.10          # m
END_TOL_YAW = 0.05         # rad
LANDMARK_TOL = 0.10        # m
NEES_MAX = 16.27           # chi2(3 dof) at 99.9 %
TIMEOUT = 5.0              # s for any single answer of the node


def nsec(t):
    return rospy.Time.from_sec(t).to_nsec()


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def odom_msg(t, v, w, x=0.0, y=0.0, yaw=0.0):
    m = Odometry()
    m.header.stamp = rospy.Time.from_sec(t)
    m.header.frame_id = 'odom_noise'
    m.child_frame_id = 'base_link'
    m.pose.pose.position.x, m.pose.pose.position.y = x, y
    m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    m.twist.twist.linear.x = v
    m.twist.twist.angular.z = w
    return m


def frame_msg(t, seen, frame='base_link'):
    out = PointArray()
    for mid, xy, sig in seen:
        bp = BetterPoints()
        bp.id = int(mid)
        for field, vec in ((bp.position, (xy[0], xy[1], 0.0)),
                           (bp.deviation, (sig[0], sig[1], 0.01))):
            field.header.stamp = rospy.Time.from_sec(t)
            field.header.frame_id = frame
            field.point.x, field.point.y, field.point.z = [float(v) for v in vec]
        out.points.append(bp)
    return out


class TestEkfNode(unittest.TestCase):

    def setUp(self):
        self.lock = threading.Condition()   # callbacks notify: lock-step without polling
        self.waited = {}                    # s spent waiting for the node, per kind of answer
        self.poses = []           # (stamp ns, Odometry)
        self.maps = []
        self.landmark_arrays = []
        self.paths = []
        self.logs = []
        subs = [rospy.Subscriber(NODE + '/pose', Odometry, self._on_pose, queue_size=10000,
                                 tcp_nodelay=True),
                rospy.Subscriber(NODE + '/map', LandmarkArray, self._on_map, queue_size=1000,
                                 tcp_nodelay=True),
                rospy.Subscriber(NODE + '/landmarks', MarkerArray, self._on_markers,
                                 queue_size=1000),
                rospy.Subscriber(NODE + '/path', Path, self._on_path, queue_size=1000),
                rospy.Subscriber('/rosout', Log, self._on_log, queue_size=1000)]
        self.subs = subs
        # lock step: small messages one by one, so no Nagle delays (40 ms each otherwise)
        self.pub_odom = rospy.Publisher('/odomNoise', Odometry, queue_size=100, tcp_nodelay=True)
        self.pub_frames = rospy.Publisher('/correctedPosition', PointArray, queue_size=100,
                                          tcp_nodelay=True)
        wait_for_publisher_connections(self.pub_odom)
        wait_for_publisher_connections(self.pub_frames)
        for topic in ('/pose', '/map', '/landmarks', '/path'):
            wait_for_subscriber_on_node(NODE, NODE + topic)
        wait_for_subscriber_on_node(NODE, '/rosout')

    # -- callbacks ---------------------------------------------------------------------
    def _on_pose(self, msg):
        with self.lock:
            self.poses.append((msg.header.stamp.to_nsec(), msg))
            self.lock.notify_all()

    def _on_map(self, msg):
        with self.lock:
            self.maps.append(msg)
            self.lock.notify_all()

    def _on_markers(self, msg):
        with self.lock:
            self.landmark_arrays.append(msg)

    def _on_path(self, msg):
        with self.lock:
            self.paths.append(msg)

    def _on_log(self, msg):
        if msg.name == NODE:
            with self.lock:
                self.logs.append(msg)

    # -- driving -----------------------------------------------------------------------
    def send_odom(self, t, v, w, x=0.0, y=0.0, yaw=0.0, wait=True):
        """Publish one odometry message; with ``wait``, until the pose at its stamp comes.

        (Only a pose received after the publication counts: after the reset the stamps of
        the run come again.)"""
        with self.lock:
            n = len(self.poses)
        self.pub_odom.publish(odom_msg(t, v, w, x, y, yaw))
        if wait:
            self.wait_for(lambda: any(s == nsec(t) for s, _ in self.poses[n:]),
                          'the pose at %.3f s' % t)

    def wait_for(self, cond, what, timeout=TIMEOUT):
        t0 = time.time()
        key = what.split(' at ')[0]
        try:
            self._wait_for(cond, what, timeout)
        finally:
            self.waited[key] = self.waited.get(key, 0.0) + time.time() - t0

    def _wait_for(self, cond, what, timeout=TIMEOUT):
        with self.lock:
            if not self.lock.wait_for(cond, timeout):
                raise AssertionError('timed out after %.0f s waiting for %s' % (timeout, what))

    def send_frame(self, t, seen, frame='base_link', wait=True):
        """Publish one marker frame; with ``wait``, until the map at its stamp comes."""
        with self.lock:
            n = len(self.maps)
        self.pub_frames.publish(frame_msg(t, seen, frame))
        if wait:
            self.wait_for(lambda: any(m.header.stamp.to_nsec() == nsec(t) for m in self.maps[n:]),
                          'the map at %.3f s' % t)

    def last_pose(self):
        with self.lock:
            return self.poses[-1][1]

    def last_map(self):
        with self.lock:
            return self.maps[-1]

    @staticmethod
    def pose_of(msg):
        p = msg.pose.pose
        return np.array([p.position.x, p.position.y, yaw_of(p.orientation)])

    def assert_finite_pose(self, msg, what):
        vals = [msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z,
                msg.pose.pose.orientation.x, msg.pose.pose.orientation.y,
                msg.pose.pose.orientation.z, msg.pose.pose.orientation.w,
                msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.angular.z]
        vals += list(msg.pose.covariance) + list(msg.twist.covariance)
        self.assertTrue(all(math.isfinite(v) for v in vals), 'non-finite pose %s' % what)

    def assert_good_covariance(self, cov36, what):
        C = np.array(cov36).reshape(6, 6)
        self.assertTrue(np.all(np.isfinite(C)), '%s: covariance not finite' % what)
        np.testing.assert_array_equal(C, C.T, '%s: covariance not symmetric' % what)
        C3 = C[np.ix_([0, 1, 5], [0, 1, 5])]
        self.assertGreater(float(np.min(np.linalg.eigvalsh(C3))), 0.0,
                           '%s: covariance not positive definite' % what)
        return C3

    def check_alive(self, t, v=0.2, w=0.1, what=''):
        """A good odometry message at t must give a finite pose; the node answers a ping."""
        self.send_odom(t, v, w)
        msg = self.last_pose()
        self.assertEqual(msg.header.stamp.to_nsec(), nsec(t))
        self.assert_finite_pose(msg, 'after %s' % what)
        self.assert_good_covariance(msg.pose.covariance, 'pose after %s' % what)

    # -- the test ----------------------------------------------------------------------
    def check_smoothing(self, stamps, truth, rms_ekf, ids):
        """``~smooth``: the smoothed key poses beat the EKF's poses against the truth, the
        smoothed map has the same landmarks, within tolerance."""
        rospy.wait_for_service(NODE + '/smooth', TIMEOUT)
        got = {}
        subs = [rospy.Subscriber(NODE + '/path_smoothed', Path, lambda m: got.update(path=m)),
                rospy.Subscriber(NODE + '/map_smoothed', LandmarkArray,
                                 lambda m: got.update(map=m))]
        res = rospy.ServiceProxy(NODE + '/smooth', Trigger)()
        self.assertTrue(res.success, res.message)
        wait_until(lambda: 'path' in got and 'map' in got, TIMEOUT, 'the smoothed path and map')
        for sub in subs:
            sub.unregister()
        path, smap = got['path'], got['map']
        self.assertEqual(path.header.frame_id, 'map')
        key_t = [ps.header.stamp.to_sec() for ps in path.poses]
        self.assertTrue(all(b > a for a, b in zip(key_t[:-1], key_t[1:])))
        self.assertLessEqual(max(np.diff(key_t)), rospy.get_param(NODE + '/smoother_key_spacing')
                             + 1e-6)
        self.assertAlmostEqual(key_t[0], stamps[0], delta=1e-6)
        self.assertAlmostEqual(key_t[-1], stamps[-1], delta=1e-6)
        errs = [math.hypot(ps.pose.position.x - sc.truth_at(stamps, truth, t)[0],
                           ps.pose.position.y - sc.truth_at(stamps, truth, t)[1])
                for ps, t in zip(path.poses, key_t)]
        rms_s = float(np.sqrt(np.mean(np.square(errs))))
        worst = 0.0
        self.assertEqual(sorted(lm.id for lm in smap.landmarks), ids)
        for lm in smap.landmarks:
            err = math.hypot(lm.position.x - sc.LANDMARKS[lm.id][0],
                             lm.position.y - sc.LANDMARKS[lm.id][1])
            worst = max(worst, err)
            self.assertLess(err, LANDMARK_TOL, 'smoothed landmark %d off by %.3f m' % (lm.id, err))
            self.assertGreater(float(np.min(np.linalg.eigvalsh(
                np.array(lm.covariance).reshape(2, 2)))), 0.0)
        rospy.loginfo('check_ekf: %s; key poses RMS %.4f m (EKF poses %.4f m), largest smoothed '
                      'landmark error %.3f m', res.message, rms_s, rms_ekf, worst)
        self.assertLess(rms_s, rms_ekf, 'the smoothed trajectory is not better than the EKF')

    def test_ekf(self):
        run = sc.make_run(SEED)
        stamps, truth = run['truth']
        frames = dict((f[0], f) for f in run['frames'] if f[2])   # empty frames: no stamp
        odom = run['odom']
        t_start = time.time()
        path_lengths = []
        sent_frames = 0
        for k, (t, v, w, x, y, yaw) in enumerate(odom):
            last_of_batch = k % sc.FRAME_EVERY == 0 or k == len(odom) - 1
            self.send_odom(t, v, w, x, y, yaw, wait=last_of_batch)
            if k in frames:
                _, tf, seen = frames[k]
                self.send_frame(tf, seen)
                sent_frames += 1
                if sent_frames % 40 == 0:
                    with self.lock:
                        if self.paths:
                            path_lengths.append(len(self.paths[-1].poses))
        elapsed = time.time() - t_start
        rospy.loginfo('check_ekf: waited %s', self.waited)
        time.sleep(0.3)

        # -- every pose of the run against the truth --------------------------------
        with self.lock:
            poses = list(self.poses)
        index = dict((nsec(t), k) for k, t in enumerate(stamps))
        errs = []
        off_stamps = [s for s, _ in poses if s not in index]
        self.assertEqual(off_stamps[:5], [], '%d poses at stamps that no odometry had'
                         % len(off_stamps))

        def k_of(stamp):     # the odometry message of a pose
            return index[stamp]
        for stamp, msg in poses:
            self.assertEqual(msg.header.frame_id, 'map')
            self.assertEqual(msg.child_frame_id, 'base_link')
            self.assert_finite_pose(msg, 'of the run')
            errs.append(math.hypot(*(self.pose_of(msg)[:2] - truth[k_of(stamp), :2])))
        got_k = set(k_of(s) for s, _ in poses)
        self.assertEqual(len(got_k), len(odom), 'a pose for every odometry message')
        dr = np.array([o[3:] for o in odom])
        dr_err = np.hypot(dr[:, 0] - truth[:, 0], dr[:, 1] - truth[:, 1])
        rms, rms_dr = float(np.sqrt(np.mean(np.square(errs)))), float(np.sqrt(np.mean(dr_err ** 2)))

        end = self.last_pose()
        self.assertEqual(k_of(end.header.stamp.to_nsec()), len(stamps) - 1)
        e = self.pose_of(end) - truth[-1]
        e[2] = sc.wrap(e[2])
        e_dr = dr[-1] - truth[-1]
        e_dr[2] = sc.wrap(e_dr[2])
        C3 = self.assert_good_covariance(end.pose.covariance, 'final pose')
        nees = float(e.dot(np.linalg.solve(C3, e)))
        rospy.loginfo('check_ekf: %d odometry messages, %d marker frames in %.1f s; final error '
                      'EKF %.3f m %.4f rad, dead reckoning %.3f m %.4f rad; RMS EKF %.3f m, dead '
                      'reckoning %.3f m; NEES %.2f; final sigma x %.3f y %.3f yaw %.4f',
                      len(odom), sent_frames, elapsed, math.hypot(e[0], e[1]), abs(e[2]),
                      math.hypot(e_dr[0], e_dr[1]), abs(e_dr[2]), rms, rms_dr, nees,
                      math.sqrt(C3[0, 0]), math.sqrt(C3[1, 1]), math.sqrt(C3[2, 2]))
        self.assertLess(math.hypot(e[0], e[1]), END_TOL_XY)
        self.assertLess(abs(e[2]), END_TOL_YAW)
        self.assertLess(math.hypot(e[0], e[1]), math.hypot(e_dr[0], e_dr[1]),
                        'no better than the noisy odometry at the end')
        self.assertLess(rms, 0.5 * rms_dr, 'not clearly better than the noisy odometry (RMS)')
        self.assertLess(nees, NEES_MAX, 'the covariance does not cover the error')

        # -- the map ------------------------------------------------------------------
        lm = self.last_map()
        self.assertEqual(lm.header.frame_id, 'map')
        ids = sorted(mark.id for mark in lm.landmarks)
        self.assertEqual(ids, sorted(sc.LANDMARKS))
        worst = 0.0
        for mark in lm.landmarks:
            err = math.hypot(mark.position.x - sc.LANDMARKS[mark.id][0],
                             mark.position.y - sc.LANDMARKS[mark.id][1])
            worst = max(worst, err)
            self.assertLess(err, LANDMARK_TOL, 'landmark %d off by %.3f m' % (mark.id, err))
            cov = np.array(mark.covariance).reshape(2, 2)
            self.assertTrue(np.all(np.isfinite(cov)))
            self.assertAlmostEqual(cov[0, 1], cov[1, 0], delta=1e-15)
            self.assertGreater(float(np.min(np.linalg.eigvalsh(cov))), 0.0,
                               'landmark %d: covariance not positive definite' % mark.id)
            self.assertGreater(mark.observations, 0)
        rospy.loginfo('check_ekf: map %s, largest landmark error %.3f m, observations %s',
                      ids, worst, dict((mark.id, mark.observations) for mark in lm.landmarks))
        with self.lock:
            ma = self.landmark_arrays[-1]
        self.assertEqual(ma.markers[0].action, Marker.DELETEALL, 'rviz would keep stale markers')
        labels = dict((m.id, m) for m in ma.markers if m.ns == 'labels')
        bodies = dict((m.id, m) for m in ma.markers if m.ns == 'landmarks')
        self.assertEqual(sorted(labels), ids)
        self.assertEqual(sorted(bodies), ids)
        for mark in lm.landmarks:
            self.assertEqual(labels[mark.id].type, Marker.TEXT_VIEW_FACING)
            self.assertEqual(labels[mark.id].text, str(mark.id))
            self.assertEqual(bodies[mark.id].header.frame_id, 'map')
            self.assertAlmostEqual(bodies[mark.id].pose.position.x, mark.position.x, delta=1e-9)
            self.assertAlmostEqual(bodies[mark.id].pose.position.y, mark.position.y, delta=1e-9)

        # -- the path -------------------------------------------------------------------
        with self.lock:
            path = self.paths[-1]
        path_lengths.append(len(path.poses))
        self.assertEqual(path.header.frame_id, 'map')
        self.assertTrue(all(b > a for a, b in zip(path_lengths[:-1], path_lengths[1:])),
                        'the path does not grow: %s' % path_lengths)
        self.assertGreaterEqual(len(path.poses), int(0.9 * sc.DURATION / 0.2))
        rospy.loginfo('check_ekf: path lengths %s', path_lengths)

        # -- smoothing (~smoother: true in ekf.test): the ~smooth service --------------------
        self.check_smoothing(stamps, truth, rms, ids)

        # -- bad inputs -------------------------------------------------------------------
        n_landmarks = len(lm.landmarks)
        t = stamps[-1]
        step = sc.ODOM_DT
        with self.lock:
            n_poses = len(self.poses)
        # inf and NaN twists: dropped, no pose at their stamps
        t += step
        bad_t = [t]
        self.send_odom(t, float('inf'), 0.1, wait=False)
        t += step
        bad_t.append(t)
        self.send_odom(t, 0.2, float('nan'), wait=False)
        t += step
        self.check_alive(t, what='inf / NaN twists')
        # a frame with a NaN position, a NaN deviation and one good sighting
        pose_now = self.pose_of(self.last_pose())
        good = sc.visible(pose_now)
        t_frame = t - 0.01
        seen = [(16, np.array([float('nan'), 0.5]), np.array([0.02, 0.01])),
                (17, np.array([1.0, 0.2]), np.array([float('nan'), 0.01])),
                (18, np.array([1.0, float('inf')]), np.array([0.02, 0.01]))]
        seen += [(mid, xy, np.array(sc.deviation(xy))) for mid, xy in good]
        self.send_frame(t_frame, seen)
        self.assertEqual(len(self.last_map().landmarks), n_landmarks)
        t += step
        self.check_alive(t, what='NaN markers')
        # an empty PointArray: nothing to do, nothing published, no harm
        with self.lock:
            n_maps = len(self.maps)
        self.pub_frames.publish(PointArray())
        t += step
        self.check_alive(t, what='an empty PointArray')
        # markers in the camera frame instead of base_link: dropped, the frame still counts
        self.send_frame(t - 0.01, [(19, np.array([0.0, 0.0]), np.array([0.02, 0.02]))],
                        frame='camera_aruco')
        self.assertEqual(len(self.last_map().landmarks), n_landmarks)
        t += step
        self.check_alive(t, what='markers in a wrong frame')
        # messages older than already processed: odometry (dropped), a marker frame behind
        # the last applied one but within max_marker_age (re-filtered: applied at its own
        # stamp, its map comes) and one older than max_marker_age behind the odometry (dropped)
        old = t - 0.5
        bad_t.append(old)
        self.send_odom(old, 0.2, 0.1, wait=False)
        self.send_frame(t - 0.2, [(16, np.array([1.0, 0.0]), np.array([0.02, 0.01]))])
        with self.lock:
            n_maps = len(self.maps)
        too_old = t - rospy.get_param(NODE + '/max_marker_age') - 0.3
        self.send_frame(too_old, [(16, np.array([1.0, 0.0]), np.array([0.02, 0.01]))],
                        wait=False)
        t += step
        self.check_alive(t, what='old messages')
        time.sleep(0.2)
        with self.lock:
            self.assertEqual(len(self.maps), n_maps, 'a frame older than max_marker_age was '
                             'applied')
            bad = [s for s, _ in self.poses[n_poses:] if s in set(nsec(b) for b in bad_t)]
        self.assertEqual(bad, [], 'a pose was published for a dropped odometry message')
        with self.lock:
            warned = [entry.msg for entry in self.logs if entry.level == Log.WARN]
        for word in ('non-finite', 'older than'):
            self.assertTrue(any(word in m for m in warned),
                            'no warning about %r: %s' % (word, warned))

        # -- a jump back by 10 s: the node resets ----------------------------------------
        with self.lock:
            n_logs = len(self.logs)
            n_paths = len(self.paths)
        t_jump = t - 10.0
        self.send_odom(t_jump, 0.0, 0.0, 0.0, 0.0, 0.0)     # odomNoise restarts at 0 too
        reset_pose = self.last_pose()
        np.testing.assert_allclose(self.pose_of(reset_pose), [0.0, 0.0, 0.0], atol=1e-12)
        C3 = self.assert_good_covariance(reset_pose.pose.covariance, 'pose after the reset')
        # the initial covariance: initial_pose_sigma² (+ the fresh integrator's integrator_P0)
        want = np.square(rospy.get_param(NODE + '/initial_pose_sigma')) \
            + rospy.get_param(NODE + '/integrator_P0')
        np.testing.assert_allclose(np.diag(C3), want, rtol=1e-9)
        wait_until(lambda: any('reset' in entry.msg and entry.level == Log.WARN
                               for entry in self.logs[n_logs:]),
                   TIMEOUT, 'the node to warn that it resets')
        wait_until(lambda: len(self.paths) > n_paths and len(self.paths[-1].poses) <= 1, TIMEOUT,
                   'the path to restart')
        wait_until(lambda: self.maps and not self.maps[-1].landmarks, TIMEOUT,
                   'the map to be republished empty after the reset')
        wait_until(lambda: ([m.action for m in self.landmark_arrays[-1].markers]
                            == [Marker.DELETEALL]),
                   TIMEOUT, 'the landmark markers to be cleared after the reset (last actions: %s)'
                   % [m.action for m in self.landmark_arrays[-1].markers])
        # and it goes on from there: odometry and a frame after the reset
        t = t_jump
        for _ in range(10):
            t += step
            self.send_odom(t, 0.2, 0.0)
        self.send_frame(t - 0.01, [(20, np.array([1.5, 0.1]), np.array([0.02, 0.01]))])
        self.assertEqual(self.last_map().landmarks, [], 'a landmark from a single sighting')
        t += step
        self.check_alive(t, what='the reset')
        p = self.pose_of(self.last_pose())
        self.assertAlmostEqual(p[0], 0.2 * 11 * step, delta=0.02)

        self.assertTrue(rosnode.rosnode_ping(NODE, max_count=1, verbose=False),
                        '%s does not answer a ping' % NODE)
        with self.lock:
            for _, msg in self.poses:
                self.assert_finite_pose(msg, 'at any time')
            errors = [entry.msg for entry in self.logs if entry.level >= Log.ERROR]
        self.assertEqual(errors, [], 'the node logged errors')


if __name__ == '__main__':
    rospy.init_node('check_ekf')
    rostest.rosrun('ar_markers_correction', 'check_ekf', TestEkfNode, sys.argv)
