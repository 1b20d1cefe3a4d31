#!/usr/bin/env python3
"""rostest checker of robot mode (launch/robot.launch sim:=true): the tf chain, the services,
localization on a saved map.

Started by ``test/robot.test`` (``transform_tolerance`` 0.1, the default) and
``test/robot_tf_exact.test`` (0) with the live simulator in simulated time, faster than real
time. The simulator's ``/odom`` is the true pose in ``odom``, and the EKF starts at the first
odometry pose, so ``map`` is the world frame: the truth of every pose is the ``/odom`` pose at
its stamp.

Phases (``~phases``, comma-separated):

``tf`` (until ``~tf_until`` s of run time)
    Every ``~pose`` is looked up as ``map → base_link`` through tf at its stamp, as a consumer
    would (waiting up to ``LOOKUP_TIMEOUT`` for the data, as a tf2 MessageFilter does); no
    lookup may fail (no extrapolation, no missing link). tf against the pose: with
    ``transform_tolerance`` 0 equal within ``EXACT_TOL``; otherwise the median error within
    ``MEDIAN_TOL`` and 90 % within ``P90_TOL``. One pose per stamp on ``~pose``, the same
    poses on ``~pose_with_covariance``, one ``map → odom`` per stamp, each at a pose's stamp
    + the tolerance (the first also at its own stamp). The SLAM pose against the truth.
``localization``
    A second turtlebotEKF in ``mode: localization``, started by this checker at the start on
    a map file of the world's markers (their positions drawn, seeded, from a correlated joint
    covariance, written by ``save_map``), gets no marker frame during the tf phase: it
    publishes no pose and says "not localized" on /diagnostics. Then ``~save_map`` of the
    SLAM node writes its map (with its joint covariance; read back by ``load_saved_map``, the
    landmarks near the world's markers), the frames flow to the second node, which localizes
    and then tracks the truth; it never writes its map file.
``services`` (the robot parked after the run)
    ``~set_pose`` and ``/initialpose`` put the pose where they say with that covariance;
    refused requests (another frame, NaN, a covariance that is not positive definite) are
    answered or counted on /diagnostics and change nothing; ``~reset`` restarts at the
    odometry pose with an empty map.
``empty_map`` (before the simulator starts)
    ``~save_map`` refuses the empty map.
"""
import collections
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import unittest

import numpy as np
import rospkg
import rospy
import rostest
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage

from ar_markers_correction.msg import LandmarkArray, PointArray
from ar_markers_correction.srv import SetPose
from ar_markers_correction.core.map_file import load_saved_map, save_map
from ar_markers_correction.nodes.messages import SIM_T0
from ar_markers_correction.sim.world import load_world

from rostest_helpers import wait_for_subscriber_on_node, wait_until

NODE = '/turtlebotEKF'
LOC_NODE = '/ekf_localization'
EXACT_TOL = 1e-6          # m and rad, tf against ~pose with transform_tolerance 0
MEDIAN_TOL = 0.002        # m, ... with the default tolerance
P90_TOL = 0.01            # m
LOOKUP_TIMEOUT = 2.0      # s of ROS time a consumer waits for the transform
SLAM_TOL = 0.10           # m, SLAM pose against the truth (RMS over the tf phase)
LANDMARK_TOL = 0.10       # m, saved landmarks against the world's markers
LOC_TOL = 0.10            # m, localization pose against the truth (RMS once localized)
TIMEOUT = 30.0            # wall s for any single answer


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def pose_of(p):
    """``[x, y, yaw]`` of a geometry_msgs/Pose."""
    return np.array([p.position.x, p.position.y, yaw_of(p.orientation)])


def cov3(cov36):
    return np.array(cov36).reshape(6, 6)[np.ix_([0, 1, 5], [0, 1, 5])]


def pose_request(frame, pose, cov):
    """A PoseWithCovarianceStamped at ``pose`` (3,) with the x/y/yaw covariance ``cov``."""
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = frame
    msg.header.stamp = rospy.Time.now()
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pose[0]), float(pose[1])
    msg.pose.pose.orientation.z = math.sin(pose[2] / 2.0)
    msg.pose.pose.orientation.w = math.cos(pose[2] / 2.0)
    C = np.zeros((6, 6))
    idx = [0, 1, 5]
    C[np.ix_(idx, idx)] = cov
    C[2, 2] = C[3, 3] = C[4, 4] = 1e-9
    msg.pose.covariance = [float(v) for v in C.ravel()]
    return msg


class Recorder(object):
    """Everything the checker hears, under one lock."""

    def __init__(self):
        self.lock = threading.Lock()
        self.poses = []          # (stamp ns, Odometry) of ~pose
        self.pwc = []            # (stamp ns, PoseWithCovarianceStamped)
        self.map_odom = []       # stamp ns of every map -> odom
        self.odom = {}           # stamp ns -> true pose (3,)
        self.maps = []
        self.loc_poses = []
        self.diagnostics = {}    # hardware_id -> [DiagnosticStatus]
        self.lookups = {}        # stamp ns -> (tf pose (3,)) or exception text
        self.relay = False

    def add(self, name, item):
        with self.lock:
            getattr(self, name).append(item)

    def copy(self, name):
        with self.lock:
            return list(getattr(self, name))


class TestRobotMode(unittest.TestCase):

    def setUp(self):
        self.tolerance = float(rospy.get_param(NODE + '/transform_tolerance'))
        self.base = rospy.get_param(NODE + '/base_frame')
        self.phases = rospy.get_param('~phases', 'tf').split(',')
        self.tf_until = float(rospy.get_param('~tf_until', 15.0))
        self.duration = float(rospy.get_param('/simulator/duration'))
        self.map_file = rospy.get_param(NODE + '/map_file')
        self.world = load_world(rospy.get_param('/simulator/world'))
        self.rec = Recorder()
        self.buffer = tf2_ros.Buffer(cache_time=rospy.Duration(600.0))
        self.listener = tf2_ros.TransformListener(self.buffer)
        self.jobs = queue.Queue()
        self.worker = threading.Thread(target=self._lookups, daemon=True)
        self.worker.start()
        self.loc_process = None
        self.pub_loc_markers = rospy.Publisher('/loc_markers', PointArray, queue_size=50)
        self.pub_initialpose = rospy.Publisher('/initialpose', PoseWithCovarianceStamped,
                                               queue_size=5, latch=False)
        self.subs = [
            rospy.Subscriber(NODE + '/pose', Odometry, self._on_pose, queue_size=10000),
            rospy.Subscriber(NODE + '/pose_with_covariance', PoseWithCovarianceStamped,
                             lambda m: self.rec.add('pwc', (m.header.stamp.to_nsec(), m)),
                             queue_size=10000),
            rospy.Subscriber(NODE + '/map', LandmarkArray, lambda m: self.rec.add('maps', m),
                             queue_size=100),
            rospy.Subscriber('/tf', TFMessage, self._on_tf, queue_size=10000),
            rospy.Subscriber('/odom', Odometry, self._on_odom, queue_size=10000),
            rospy.Subscriber('/diagnostics', DiagnosticArray, self._on_diagnostics,
                             queue_size=100),
            rospy.Subscriber(LOC_NODE + '/pose', Odometry,
                             lambda m: self.rec.add('loc_poses', (m.header.stamp.to_nsec(), m)),
                             queue_size=10000),
            rospy.Subscriber('/correctedPosition', PointArray, self._on_frame, queue_size=100),
        ]
        # the simulator starts sim_start_delay wall s after the nodes subscribed: be there
        for topic in ('/pose', '/pose_with_covariance', '/map'):
            wait_for_subscriber_on_node(NODE, NODE + topic, timeout=TIMEOUT)
        wait_for_subscriber_on_node('/simulator', '/odom', timeout=TIMEOUT)

    def tearDown(self):
        self._stop_localization_node()
        for path in (self.map_file, self.map_file + '.loc.yaml'):
            if path and os.path.exists(path):
                os.unlink(path)

    # -- callbacks ---------------------------------------------------------------------
    def _on_pose(self, msg):
        self.rec.add('poses', (msg.header.stamp.to_nsec(), msg))
        self.jobs.put(msg.header.stamp)

    def _on_tf(self, msg):
        for t in msg.transforms:
            if t.header.frame_id == 'map' and t.child_frame_id == 'odom':
                self.rec.add('map_odom', t.header.stamp.to_nsec())

    def _on_odom(self, msg):
        with self.rec.lock:
            self.rec.odom[msg.header.stamp.to_nsec()] = pose_of(msg.pose.pose)

    def _on_diagnostics(self, msg):
        # the node's own status ("<node>: counters"); its input monitor's statuses share the
        # hardware_id and say other things ("No data since last update" while frames are held)
        with self.rec.lock:
            for st in msg.status:
                if st.name.endswith(': counters'):
                    self.rec.diagnostics.setdefault(st.hardware_id, []).append(st)

    def _on_frame(self, msg):
        if self.rec.relay and not rospy.is_shutdown():
            try:
                self.pub_loc_markers.publish(msg)
            except rospy.ROSException:      # closed at shutdown
                pass

    def _lookups(self):
        """The consumer: map -> base_frame at each pose's stamp, waiting as tf2 filters do."""
        while not rospy.is_shutdown():
            try:
                stamp = self.jobs.get(timeout=0.5)
            except queue.Empty:
                continue
            try:
                tf = self.buffer.lookup_transform('map', self.base, stamp,
                                                  rospy.Duration(LOOKUP_TIMEOUT))
                tr, q = tf.transform.translation, tf.transform.rotation
                out = np.array([tr.x, tr.y, yaw_of(q)])
            except (tf2_ros.LookupException, tf2_ros.ConnectivityException,
                    tf2_ros.ExtrapolationException, tf2_ros.TransformException) as err:
                out = '%s: %s' % (type(err).__name__, err)
            except rospy.ROSInterruptException:     # the test is over: its node shuts down
                return
            with self.rec.lock:
                self.rec.lookups[stamp.to_nsec()] = out

    # -- helpers -------------------------------------------------------------------------
    def run_time(self):
        return rospy.Time.now().to_sec() - SIM_T0

    def wait_run_time(self, t, what):
        wait_until(lambda: self.run_time() >= t, 4.0 * TIMEOUT, what)

    def wait_pose_time(self, t, what):
        """Wait until the EKF's newest pose refers to run time ``t`` or later (a loaded
        machine: the node may be seconds behind the clock with its odometry queue)."""
        def caught_up():
            poses = self.rec.copy('poses')
            return bool(poses) and poses[-1][1].header.stamp.to_sec() - SIM_T0 >= t
        wait_until(caught_up, 4.0 * TIMEOUT, what)

    def poses_after(self, n, count, name='poses'):
        """Wait for ``count`` poses after the ``n`` first; the last of them."""
        wait_until(lambda: len(self.rec.copy(name)) >= n + count, TIMEOUT,
                   '%d new poses on %s' % (count, name))
        return self.rec.copy(name)[n + count - 1][1]

    def truth_at(self, stamp_ns):
        with self.rec.lock:
            return self.rec.odom.get(stamp_ns)

    def diagnostics_of(self, node):
        with self.rec.lock:
            return list(self.rec.diagnostics.get(node, []))

    def values_of(self, status):
        return dict((kv.key, kv.value) for kv in status.values)

    # -- the test ----------------------------------------------------------------------
    def test_robot_mode(self):
        if 'localization' in self.phases:
            self._start_localization_node(self.world_map())
        if 'empty_map' in self.phases:      # before the simulator starts (sim_start_delay)
            res = rospy.ServiceProxy(NODE + '/save_map', Trigger)()
            self.assertFalse(res.success)
            self.assertIn('empty', res.message)
        self.wait_run_time(self.tf_until, 'the run to reach %.0f s' % self.tf_until)
        self.check_tf()
        if 'localization' in self.phases:
            self.check_localization()
        if 'services' in self.phases:
            self.wait_run_time(self.duration + 1.0, 'the robot to park')
            self.wait_pose_time(self.duration + 0.5, 'the EKF to reach the parked robot')
            self.check_services()

    def check_tf(self):
        end = rospy.Time.from_sec(SIM_T0 + self.tf_until).to_nsec()
        wait_until(lambda: self.rec.copy('poses')[-1][0] >= end, TIMEOUT,
                   'the poses to reach %.0f s' % self.tf_until)    # the EKF may lag
        map_odom = self.rec.copy('map_odom')
        poses = self.rec.copy('poses')

        def looked_up():
            with self.rec.lock:
                return all(s in self.rec.lookups for s, _ in poses)
        wait_until(looked_up, TIMEOUT, 'the lookups to catch up')
        with self.rec.lock:
            lookups = dict(self.rec.lookups)
        with self.rec.lock:
            n_odom = sum(1 for s in self.rec.odom if s <= poses[-1][0])
        self.assertGreaterEqual(len(poses), 0.98 * n_odom, 'odometry without a pose')
        self.assertEqual(poses[0][0], rospy.Time.from_sec(SIM_T0).to_nsec(),
                         'the checker missed the start of the run')
        stamps = [s for s, _ in poses]
        self.assertEqual(len(set(stamps)), len(stamps), 'a stamp with two poses')
        self.assertEqual(stamps, sorted(stamps))
        # ~pose_with_covariance: the same poses (each heard on both; a loaded machine may
        # deliver one a moment later than the other)
        both = lambda: len(set(s for s, _ in self.rec.copy('pwc')) & set(stamps))  # noqa: E731
        try:
            wait_until(lambda: both() >= 0.98 * len(stamps), TIMEOUT, '')
        except AssertionError:
            self.fail('%d of %d poses heard on ~pose_with_covariance (%d messages)'
                      % (both(), len(stamps), len(self.rec.copy('pwc'))))
        by_stamp = dict(poses)
        pwc = [(s, m) for s, m in self.rec.copy('pwc') if s in by_stamp]
        self.assertEqual(len(set(s for s, _ in pwc)), len(pwc), 'a stamp with two poses')
        for s, msg in pwc:
            self.assertEqual(msg.pose, by_stamp[s].pose)
        self.assertEqual(len(set(map_odom)), len(map_odom), 'two map -> odom at one stamp')
        tol_ns = rospy.Duration.from_sec(self.tolerance).to_nsec()
        # a transform may come before its pose (two connections): those of the poses heard
        map_odom = [s for s in map_odom if s <= stamps[-1] + tol_ns]
        with self.rec.lock:
            odom_stamps = set(self.rec.odom)
        # every pose at an odometry stamp (odom_delay 0; a loaded machine may lose one of
        # the checker's own /odom messages: at most 0.2 % unheard)
        unheard = set(stamps) - odom_stamps
        self.assertLessEqual(len(unheard), max(1, 0.002 * len(stamps)),
                             'poses at stamps of no odometry: %s' % sorted(unheard)[:5])
        # every map -> odom at an odometry (= pose) stamp + the tolerance (the first also at
        # its own), every pose with its map -> odom
        self.assertEqual(set(map_odom) - set(s + tol_ns for s in odom_stamps | set(stamps)),
                         set([stamps[0]]) if tol_ns else set(),
                         'map -> odom at other stamps than odometry + tolerance')
        # (the newest poses' transforms may still be on their way: two connections)
        settled = [s for s in stamps if s <= stamps[-1] - 500000000]
        self.assertEqual(set(s + tol_ns for s in settled) - set(map_odom), set(),
                         'a pose without its map -> odom')
        errs, yaws, failed, truth_err = [], [], [], []
        for s, msg in poses:
            got = lookups.get(s)
            if not isinstance(got, np.ndarray):
                failed.append(got)
                continue
            p = pose_of(msg.pose.pose)
            errs.append(math.hypot(*(got[:2] - p[:2])))
            yaws.append(abs(wrap(got[2] - p[2])))
            true = self.truth_at(s)
            if true is not None:
                truth_err.append(math.hypot(*(p[:2] - true[:2])))
        self.assertEqual(failed[:3], [], '%d of %d lookups failed' % (len(failed), len(poses)))
        errs, yaws = np.array(errs), np.array(yaws)
        rms = float(np.sqrt(np.mean(np.square(truth_err))))
        rospy.loginfo('check_robot: transform_tolerance %.3f s: %d poses, tf against ~pose: '
                      'median %.2e m, 90 %% %.2e m, max %.2e m, max yaw %.2e rad; map -> odom %d; '
                      'SLAM against the truth RMS %.3f m', self.tolerance, len(poses),
                      np.median(errs), np.percentile(errs, 90), errs.max(), yaws.max(),
                      len(map_odom), rms)
        if self.tolerance == 0.0:
            self.assertLess(errs.max(), EXACT_TOL)
            self.assertLess(yaws.max(), EXACT_TOL)
        else:
            self.assertLess(np.median(errs), MEDIAN_TOL)
            self.assertLess(np.percentile(errs, 90), P90_TOL)
            self.assertGreater(errs.max(), 0.0, 'future-dated, yet equal: the test cannot fail')
        self.assertLess(rms, SLAM_TOL)

    # -- localization ------------------------------------------------------------------
    def check_saved_map(self):
        res = rospy.ServiceProxy(NODE + '/save_map', Trigger)()
        self.assertTrue(res.success, res.message)
        saved = load_saved_map(self.map_file)
        n = len(saved.entries)
        self.assertGreaterEqual(n, 3, 'only %d landmarks mapped' % n)
        self.assertEqual(saved.joint.shape, (2 * n, 2 * n))
        off = saved.joint.copy()
        for k in range(n):
            off[2 * k:2 * k + 2, 2 * k:2 * k + 2] = 0.0
        self.assertGreater(np.abs(off).max(), 1e-6, 'the saved map lost its correlations')
        truth = dict(zip(self.world.marker_ids, self.world.marker_positions))
        for mid, (m, _, _) in saved.entries.items():
            err = math.hypot(*(m - truth[mid][:2]))
            self.assertLess(err, LANDMARK_TOL, 'landmark %d off by %.3f m' % (mid, err))
        rospy.loginfo('check_robot: %s; ids %s', res.message, sorted(saved.entries))
        return saved

    def world_map(self, sigma_common=0.01, sigma_own=0.01, seed=0):
        """A map file of the world's markers: drawn from a joint covariance with a common
        offset of ``sigma_common`` (m, what a SLAM map shares with its start) and
        ``sigma_own`` per landmark; its path."""
        n = len(self.world.marker_ids)
        common = np.tile(np.eye(2), (n, 1))
        joint = sigma_common ** 2 * common.dot(common.T) + sigma_own ** 2 * np.eye(2 * n)
        error = np.random.RandomState(seed).multivariate_normal(np.zeros(2 * n), joint)
        entries = collections.OrderedDict(
            (int(mid), (np.asarray(p[:2]) + error[2 * k:2 * k + 2],
                        joint[2 * k:2 * k + 2, 2 * k:2 * k + 2].copy(), 10))
            for k, (mid, p) in enumerate(zip(self.world.marker_ids,
                                             self.world.marker_positions)))
        path = self.map_file + '.loc.yaml'
        save_map(path, entries, SIM_T0, 'map', joint=joint)
        with open(path) as f:
            self.loc_map_text = f.read()
        return path

    def check_localization(self):
        """The turtlebotEKF in mode localization: no frames so far, now they come."""
        self.check_saved_map()
        wait_until(lambda: any(st.level == DiagnosticStatus.WARN
                               and 'not localized' in st.message
                               for st in self.diagnostics_of(LOC_NODE)), TIMEOUT,
                   'the localization node to say it is not localized')
        n_diag = len(self.diagnostics_of(LOC_NODE))
        wait_until(lambda: len(self.diagnostics_of(LOC_NODE)) >= n_diag + 2, TIMEOUT,
                   'two more diagnostics')
        self.assertEqual(self.rec.copy('loc_poses'), [], 'a pose while not localized')
        why = self.diagnostics_of(LOC_NODE)[-1]
        self.assertEqual(why.level, DiagnosticStatus.WARN)
        self.assertIn('not localized: lost', why.message)
        self.assertEqual(self.values_of(why)['localized_now'], '0')
        rospy.loginfo('check_robot: before any frame: %s', why.message)
        wait_for_subscriber_on_node(LOC_NODE, LOC_NODE + '/pose', timeout=TIMEOUT)
        wait_until(lambda: self.pub_loc_markers.get_num_connections() > 0, TIMEOUT,
                   'the localization node to subscribe to /loc_markers')
        t_relay = self.run_time()
        self.rec.relay = True
        wait_until(lambda: self.rec.copy('loc_poses'), 2.0 * TIMEOUT,
                   'the localization node to localize')
        first = self.rec.copy('loc_poses')[0]
        t_first = first[0] * 1e-9 - SIM_T0
        self.poses_after(0, 100, 'loc_poses')
        errs = []
        for s, msg in self.rec.copy('loc_poses'):
            true = self.truth_at(s)
            if true is not None:
                errs.append(math.hypot(*(pose_of(msg.pose.pose)[:2] - true[:2])))
        rms = float(np.sqrt(np.mean(np.square(errs))))
        n_diag = len(self.diagnostics_of(LOC_NODE))
        wait_until(lambda: len(self.diagnostics_of(LOC_NODE)) > n_diag, TIMEOUT, 'diagnostics')
        now = self.values_of(self.diagnostics_of(LOC_NODE)[-1])
        rospy.loginfo('check_robot: localized %.2f s (run time) after the frames came, first '
                      'pose error %.3f m; RMS %.3f m over %d poses; counters %s',
                      t_first - t_relay, errs[0], rms, len(errs), now)
        self.assertEqual(now['localized_now'], '1')
        self.assertGreaterEqual(int(now['localized']), 1)      # the counter
        self.assertEqual(now['landmarks_added'], '0')
        self.assertLess(rms, LOC_TOL)
        self._stop_localization_node()
        with open(self.map_file + '.loc.yaml') as f:
            self.assertEqual(f.read(), self.loc_map_text, 'mode localization wrote its map file')

    def _start_localization_node(self, map_file):
        script = os.path.join(rospkg.RosPack().get_path('ar_markers_correction'), 'scripts',
                              'turtlebotEKF.py')
        args = ['/usr/bin/python3', script, '__name:=' + LOC_NODE.strip('/'),
                'odom:=/odom', 'correctedPosition:=/loc_markers', '_mode:=localization',
                '_map_file:=' + map_file, '_publish_tf:=false', '_base_frame:=' + self.base,
                '_initialpose_topic:=/loc_initialpose', '_measurement_sigma_floor:=0.005',
                # a loaded machine: frames wait longer for the odometry (they are relayed)
                '_max_queued_frames:=300', '_max_marker_age:=1.0']
        self.loc_process = subprocess.Popen(args, stdout=subprocess.DEVNULL)

    def _stop_localization_node(self):
        proc, self.loc_process = self.loc_process, None
        if proc is None or proc.poll() is not None:
            return
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(15.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    # -- services ----------------------------------------------------------------------
    def check_pose_request(self, send, target, cov, what, check_cov=True):
        """``send()`` asks for ``target`` with ``cov``; a pose after it must say so, and ten
        poses later still (the covariance only right after the request: it grows with the
        time parked)."""
        n = len(self.rec.copy('poses'))
        send()

        def first_there():
            """Index of the first pose after ``n`` at the target (a loaded machine may still
            deliver poses from before the request), or None."""
            for k, (_, m) in enumerate(self.rec.copy('poses')[n:]):
                p = pose_of(m.pose.pose)
                if math.hypot(*(p[:2] - target[:2])) < 0.005 and \
                        abs(wrap(p[2] - target[2])) < 0.005:
                    return n + k
            return None
        wait_until(lambda: first_there() is not None, TIMEOUT, '%s: a pose at the target' % what)
        k = first_there()
        C = cov3(self.rec.copy('poses')[k][1].pose.covariance)
        msg = self.poses_after(k, 10)      # still there: parked, later sightings are all gated
        got = pose_of(msg.pose.pose)
        rospy.loginfo('check_robot: %s: asked %s, got %s; sigma asked %s, got %s', what,
                      np.round(target, 4), np.round(got, 4), np.round(np.sqrt(np.diag(cov)), 4),
                      np.round(np.sqrt(np.diag(C)), 4))
        self.assertLess(math.hypot(*(got[:2] - target[:2])), 0.005, what)
        self.assertLess(abs(wrap(got[2] - target[2])), 0.005, what)
        if check_cov:
            np.testing.assert_allclose(C, cov, rtol=0.1, atol=2e-5, err_msg=what)

    def check_services(self):
        last = self.rec.copy('poses')[-1][1]
        here = pose_of(last.pose.pose)
        set_pose = rospy.ServiceProxy(NODE + '/set_pose', SetPose)
        cov = np.array([[4e-4, 1e-4, 0.0], [1e-4, 9e-4, 0.0], [0.0, 0.0, 1e-3]])
        target = here + [0.5, -0.4, 0.3]
        replies = []
        self.check_pose_request(lambda: replies.append(set_pose(pose_request('map', target, cov))),
                                target, cov, '~set_pose')
        self.assertTrue(replies[0].success, replies[0].message)
        # a covariance small enough that the next sightings fail the gate: the pose stays
        cov = np.diag([9e-4, 4e-4, 2e-3])
        target = here + [-0.3, 0.6, -0.5]
        self.check_pose_request(lambda: self.pub_initialpose.publish(
            pose_request('map', target, cov)), target, cov, '/initialpose')
        # refusals: answered, counted, nothing changes
        bad_cov = np.array([[1e-2, 2e-2, 0.0], [2e-2, 1e-2, 0.0], [0.0, 0.0, 1e-2]])
        for req, word in ((pose_request('odom', here, cov), 'frame'),
                          (pose_request('map', here + [float('nan'), 0, 0], cov), 'finite'),
                          (pose_request('map', here, bad_cov), 'positive definite')):
            res = set_pose(req)
            self.assertFalse(res.success)
            self.assertIn(word, res.message)
        n_diag = len(self.diagnostics_of(NODE))
        self.pub_initialpose.publish(pose_request('odom', here, cov))
        wait_until(lambda: any(int(self.values_of(st).get('dropped initialpose_refused', 0)) >= 4
                               for st in self.diagnostics_of(NODE)[n_diag:]), TIMEOUT,
                   'the refusals on /diagnostics')
        self.check_pose_request(lambda: None, target, cov, 'after the refusals', check_cov=False)
        # ~reset: the next odometry is the start, the map empty
        n, n_maps = len(self.rec.copy('poses')), len(self.rec.copy('maps'))
        res = rospy.ServiceProxy(NODE + '/reset', Trigger)()
        self.assertTrue(res.success, res.message)
        wait_until(lambda: any(not m.landmarks for m in self.rec.copy('maps')[n_maps:]), TIMEOUT,
                   'the empty map after ~reset')
        t_reset = [m for m in self.rec.copy('maps')[n_maps:]
                   if not m.landmarks][0].header.stamp.to_nsec()
        after = self.rec.copy('poses')[n:]
        # a pose of an odometry message published after the reset (stamped later than the
        # empty map: a loaded machine may still deliver poses from before it) whose odometry
        # the checker heard (it may lose one of its own /odom messages); the robot is parked

        def heard():
            return [(s, m) for s, m in self.rec.copy('poses')[n:]
                    if s > t_reset and self.truth_at(s) is not None]
        wait_until(heard, TIMEOUT, 'poses after ~reset at heard odometry stamps')
        stamp, msg = heard()[0]
        np.testing.assert_allclose(pose_of(msg.pose.pose), self.truth_at(stamp), atol=2e-3)
        rospy.loginfo('check_robot: after ~reset: %d poses, pose %s = odometry %s', len(after),
                      np.round(pose_of(msg.pose.pose), 4), np.round(self.truth_at(stamp), 4))


if __name__ == '__main__':
    rospy.init_node('check_robot')
    rostest.rosrun('ar_markers_correction', 'check_robot', TestRobotMode, sys.argv)
