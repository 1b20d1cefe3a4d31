#!/usr/bin/env python3
"""rostest checker of the image pipeline (test/sim_images.test).

The live simulator renders the world's markers into camera images; our OpenCV detector, the
corrector, odomNoise and turtlebotEKF run on them. The checker listens to the truth
(``/odom``), the detections, the corrected markers, the noisy odometry and the EKF outputs,
waits (wall-clock timeout) until the simulated run is over and the robot has stood parked for
3 s, and checks

* the detector saw only the world's marker ids, and the corrector passed detections on;
* the final ``/turtlebotEKF/pose`` is within ``~position_tolerance`` (m) and
  ``~yaw_tolerance`` (rad) of the true pose at its stamp (the map frame is the world frame:
  the EKF starts at the first odometry pose, the truth);
* at least ``~min_landmarks`` landmarks are in ``/turtlebotEKF/map``, with the right ids, each
  within ``~landmark_tolerance`` (m) of the true marker position (x, y).

The numbers are printed (the noisy odometry's final error too, for comparison).
"""
import math
import sys
import threading
import time
import unittest

import rospy
import rostest
from nav_msgs.msg import Odometry
from visualization_msgs.msg import MarkerArray

from ar_markers_correction.sim.world import load_world
from ar_markers_correction.msg import LandmarkArray, PointArray
from ar_markers_correction.tools.sim_bag import T0
from ar_markers_correction.core.transforms import quaternion_to_yaw


def wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class TestSimImages(unittest.TestCase):

    def setUp(self):
        self.lock = threading.Lock()
        self.truth = {}                 # stamp (ns) -> (x, y, yaw)
        self.last_truth = None
        self.ekf = None
        self.noisy = None
        self.map = None
        self.det_ids = set()
        self.det_frames = 0
        self.det_count = 0
        self.corrected = 0
        self.subs = [
            rospy.Subscriber('/odom', Odometry, self.on_truth, queue_size=500),
            rospy.Subscriber('/turtlebotEKF/pose', Odometry, self.on_ekf, queue_size=50),
            rospy.Subscriber('/odomNoise', Odometry, self.on_noisy, queue_size=50),
            rospy.Subscriber('/turtlebotEKF/map', LandmarkArray, self.on_map, queue_size=5),
            rospy.Subscriber('/ar_detector/ar_markers', MarkerArray, self.on_dets, queue_size=50),
            rospy.Subscriber('/correctedPosition', PointArray, self.on_corrected, queue_size=50),
        ]

    @staticmethod
    def _pose(msg):
        p = msg.pose.pose
        o = p.orientation
        return (p.position.x, p.position.y, quaternion_to_yaw((o.x, o.y, o.z, o.w)))

    def on_truth(self, msg):
        with self.lock:
            self.truth[msg.header.stamp.to_nsec()] = self._pose(msg)
            self.last_truth = msg.header.stamp.to_sec()

    def on_ekf(self, msg):
        with self.lock:
            self.ekf = (msg.header.stamp.to_sec(), self._pose(msg))

    def on_noisy(self, msg):
        with self.lock:
            self.noisy = (msg.header.stamp.to_sec(), self._pose(msg))

    def on_map(self, msg):
        with self.lock:
            self.map = msg

    def on_dets(self, msg):
        with self.lock:
            self.det_frames += 1
            self.det_count += len(msg.markers)
            self.det_ids.update(m.id for m in msg.markers)

    def on_corrected(self, msg):
        with self.lock:
            self.corrected += len(msg.points)

    def truth_at(self, stamp):
        """The true pose whose stamp is nearest ``stamp`` (s)."""
        with self.lock:
            key = min(self.truth, key=lambda k: abs(k * 1e-9 - stamp))
            return key * 1e-9, self.truth[key]

    def test_pipeline_from_images(self):
        world = load_world(rospy.get_param('~world'))
        duration = float(rospy.get_param('~duration'))
        tol_xy = float(rospy.get_param('~position_tolerance'))
        tol_yaw = float(rospy.get_param('~yaw_tolerance'))
        tol_lm = float(rospy.get_param('~landmark_tolerance'))
        min_landmarks = int(rospy.get_param('~min_landmarks'))
        timeout = float(rospy.get_param('~timeout'))
        start = time.time()
        end = start + timeout
        t_done = T0 + duration + 3.0
        while time.time() < end and not rospy.is_shutdown():
            with self.lock:
                ekf_t = self.ekf[0] if self.ekf else 0.0
                if (self.last_truth is not None and self.last_truth >= t_done
                        and ekf_t >= t_done - 0.5):
                    break
            time.sleep(0.2)
        wall = time.time() - start
        with self.lock:
            self.assertIsNotNone(self.last_truth, 'no /odom from the simulator')
            self.assertGreaterEqual(self.last_truth, t_done, 'the run did not finish in %.0f s '
                                    '(truth at %.1f s)' % (timeout, self.last_truth - T0))
            self.assertIsNotNone(self.ekf, 'no /turtlebotEKF/pose')
            ekf_t, ekf_pose = self.ekf
            noisy = self.noisy
            lm = self.map
            det_ids, det_frames, det_count, corrected = (set(self.det_ids), self.det_frames,
                                                         self.det_count, self.corrected)
        truth_t, truth = self.truth_at(ekf_t)
        err_xy = math.hypot(ekf_pose[0] - truth[0], ekf_pose[1] - truth[1])
        err_yaw = abs(wrap(ekf_pose[2] - truth[2]))
        noisy_err = float('nan')
        if noisy is not None:
            _, tn = self.truth_at(noisy[0])
            noisy_err = math.hypot(noisy[1][0] - tn[0], noisy[1][1] - tn[1])
        print('\n[check_sim_images] %.1f s wall for %.0f s simulated; detector: %d frames, %d '
              'detections, ids %s; corrector: %d markers'
              % (wall, duration, det_frames, det_count, sorted(det_ids), corrected))
        print('[check_sim_images] final EKF pose error %.3f m, %.4f rad '
              '(EKF %s, truth %s at %.2f s); noisy odometry error %.3f m'
              % (err_xy, err_yaw, tuple(round(v, 3) for v in ekf_pose),
                 tuple(round(v, 3) for v in truth), truth_t - T0, noisy_err))
        world_ids = set(int(i) for i in world.marker_ids)
        self.assertGreater(det_count, 50, 'the detector found almost nothing')
        self.assertTrue(det_ids <= world_ids, 'detected ids %s not in the world %s'
                        % (sorted(det_ids - world_ids), sorted(world_ids)))
        self.assertGreater(corrected, 50, 'the corrector passed almost nothing on')
        self.assertLess(abs(truth_t - ekf_t), 0.05)
        self.assertLess(err_xy, tol_xy,
                        'final EKF position error %.3f m >= %.2f m' % (err_xy, tol_xy))
        self.assertLess(err_yaw, tol_yaw,
                        'final EKF yaw error %.3f rad >= %.2f rad' % (err_yaw, tol_yaw))
        self.assertIsNotNone(lm, 'no /turtlebotEKF/map')
        found = []
        for mark in lm.landmarks:
            self.assertIn(mark.id, world_ids,
                          'landmark id %d is not a marker of the world' % mark.id)
            m = world.marker(mark.id)
            e = math.hypot(mark.position.x - m.x, mark.position.y - m.y)
            found.append((mark.id, e))
        print('[check_sim_images] landmarks (id, error m): %s' % ', '.join(
            '%d %.3f' % f for f in sorted(found)))
        self.assertGreaterEqual(len(found), min_landmarks, 'only %d landmarks mapped' % len(found))
        bad = [f for f in found if f[1] > tol_lm]
        self.assertFalse(bad, 'landmarks farther than %.2f m from the truth: %s' % (tol_lm, bad))


if __name__ == '__main__':
    rospy.init_node('check_sim_images')
    rostest.rosrun('ar_markers_correction', 'check_sim_images', TestSimImages, sys.argv)
