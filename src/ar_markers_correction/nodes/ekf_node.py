"""ROS wrapper of the EKF-SLAM pipeline: the thesis' ``RosFilter`` (node ``turtlebotEKF.py``).

ROS Parameters (defaults in ``config/ekf.yaml``)
-----------------------------------------------
~map_frame : str, 'map'
    Frame of the estimate (REP 105 ``map``).
~base_frame : str, 'base_link'
    Robot frame; the corrected markers must be expressed in it.
~odom_frame : str, 'odom_noise'
    Frame of the input odometry, the child of ``map`` when ``~publish_tf`` is true.
~publish_tf : bool, False
    Publish ``map → odom_frame`` (REP 105) so that ``odom_frame → base_frame`` from the
    odometry source completes the tree. Off by default: the thesis' rviz view shows the
    ground truth and the noisy odometry in their own frames next to the estimate. Meant for
    odometry without a command delay: with ``odom_delay`` ≠ 0 (MRCLAM's commands) the
    transform pairs the pose at ``t + odom_delay`` with the odometry pose at ``t``, so
    ``map → base_frame`` through it is off by the motion during the delay.
~path_period : float, 0.2
    Seconds between two poses appended to ``~path``; ``~path_max_length`` (int, 20000) caps it.
~map_file : str, ''
    A YAML file (``map_file`` format) the landmark map is saved to every
    ``~map_save_period`` s (float, 10.0) and at shutdown, atomically; with ``~load_map`` (bool,
    True) a node that starts and finds it starts from that map (relocalising with
    ``relocalization_sigma``), so a restart loses nothing. '' = off. A bad file is logged as an
    error and the node starts with an empty map.
~smoother : bool, False
    Record the run (``EkfSlamPipeline(history=True)``) so that it can be smoothed: the whole
    trajectory and map re-estimated from all the data (:mod:`smoother`). Memory grows with
    the run (``docs/decisions.md`` "Smoothing a run"); the EKF's own outputs do not change.
~smoother_period : float, 0.0
    With ``~smoother``: seconds between two automatic smoothings (in a background thread;
    0 = only on request, see the ``~smooth`` service). Each smoothing solves the whole run
    again (its time and memory: ``docs/decisions.md`` "Smoothing a run").
~smoother_key_spacing : float, 1.0
    Seconds, the longest interval between two key poses of the smoother (keys sit on
    odometry stamps: a single odometry interval longer than this is not split).
~filter_file : str, ''
    A Python file defining ``TurtlebotVelocityEkf``, ``VelocityIntegrator`` and/or
    ``TurtlebotEkfSlam`` (a student's practice); the classes found replace the package's.
~<every option of core.pipeline.OPTIONS>
    The filter's noise values, initial covariances, gate probability and timing rules
    (``docs/parameters.md`` lists them with their defaults).

Subscribers
-----------
odom (nav_msgs/Odometry), remapped to /odomNoise by the launch file
    Its twist drives the velocity filter; its stamps time everything.
correctedPosition (ar_markers_correction/PointArray)
    Corrected markers in ``~base_frame`` with per-axis standard deviations.

Publishers
----------
/diagnostics (diagnostic_msgs/DiagnosticArray), 1 Hz
    Its counters: the filter's counters (updates, gated, ...), landmarks, dropped by reason;
    WARN while something is being dropped. Per input (``input_monitor``): ERROR while every
    message is refused, WARN on refusals, sequence gaps (lost messages) and a rate below
    ``~odom_rate_min`` / ``~markers_rate_min``; its rate and stamp delay.
~pose (nav_msgs/Odometry)
    Robot pose in ``~map_frame`` with its covariance (x, y, yaw filled; z, roll, pitch
    fixed by the planar model: 1e-9) and the filtered twist with its covariance. Stamped
    with the time it refers to: the odometry's stamp + ``odom_delay`` (0 by default).
~path (nav_msgs/Path)
~landmarks (visualization_msgs/MarkerArray)
    Per landmark: a cylinder at the estimate, its id as text, its 95 % covariance ellipse.
~map (ar_markers_correction/LandmarkArray, latched)
    Ids, estimates and covariances of the landmarks, for tools.
~path_smoothed (nav_msgs/Path, latched), ~map_smoothed (LandmarkArray, latched)
    With ``~smoother``: after each smoothing, the smoothed key poses (every marker frame and
    fillers every ``~smoother_key_spacing`` s) and the smoothed map; emptied on a reset.

Services
--------
~smooth (std_srvs/Trigger)
    With ``~smoother``: smooth now, publish ``~path_smoothed`` / ``~map_smoothed``; the
    response says how many keys, sightings and gated sightings, and how long it took.
    ``success`` is False (with the reason) without ``~smoother``, before any odometry, or
    while another smoothing runs.
"""
import importlib.util
import os
import threading
import time

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import Odometry, Path
from std_srvs.srv import Trigger, TriggerResponse
from visualization_msgs.msg import MarkerArray

from ar_markers_correction.msg import LandmarkArray, PointArray
from ar_markers_correction.core.map_file import MapFileError, load_map, save_map
from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.pipeline import DEFAULTS, EkfSlamPipeline
from ar_markers_correction.core.transforms import (quaternion_to_yaw, se2_compose, se2_inverse,
                                                   yaw_to_quaternion)
from ar_markers_correction.nodes.messages import (landmark_array, landmark_marker_array,
                                                  map_msg, markers_from_points, path_msg,
                                                  pose_msg, smoothed_map_msg)
from ar_markers_correction.nodes import params
from ar_markers_correction.nodes.input_monitor import InputMonitor
from ar_markers_correction.nodes.ros_util import Diagnostics, DropCounter, get_params

NODE_OPTIONS = params.EKF_NODE
NODE_DEFAULTS = NODE_OPTIONS.defaults()
#: Filter counters that deserve a (throttled) warning when they grow.
COUNTER_TEXT = {
    'gated': 'marker rejected by the chi2 gate',
    'refused': 'marker update refused by the filter (non-finite result)',
    'markers_non_finite': 'marker with non-finite values dropped',
    'markers_unmatched': 'marker frame dropped: no odometry reached its stamp in time',
    'markers_implausible': 'marker with an implausible range or sigma dropped',
    'markers_cut': 'markers beyond max_markers_per_frame cut from a frame',
}
#: Log line of each dropping status (``%s``: what was dropped).
STATUS_TEXT = {
    Status.STALE: 'dropped %s: older than what was already processed',
    Status.NON_FINITE: 'dropped %s: non-finite values',
    Status.TOO_OLD: 'dropped %s: older than the last odometry by more than max_marker_age',
    Status.NO_ODOM: 'dropped %s: no odometry received yet',
    Status.IMPLAUSIBLE: 'dropped %s: twist beyond max_linear_speed / max_angular_speed',
    Status.ZERO_STAMP: 'dropped %s: zero stamp after non-zero ones',
    Status.FUTURE: 'dropped %s: stamp too far ahead of the newest accepted one',
}
FILTER_CLASS_NAMES = ('TurtlebotVelocityEkf', 'VelocityIntegrator', 'TurtlebotEkfSlam')


def load_filter_classes(path):
    """The filter classes defined in the Python file ``path`` (a student's implementation).

    Raises ValueError when the file defines none of :data:`FILTER_CLASS_NAMES`.
    """
    spec = importlib.util.spec_from_file_location('student_filters', path)
    if spec is None:
        raise ValueError('filter_file %r is not a Python file' % path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    found = dict((n, getattr(module, n)) for n in FILTER_CLASS_NAMES if hasattr(module, n))
    if not found:
        raise ValueError('filter_file %r defines none of %s'
                         % (path, ', '.join(FILTER_CLASS_NAMES)))
    return found


def odometry_pose(msg):
    """``(x, y, yaw)`` of a nav_msgs/Odometry's pose."""
    p = msg.pose.pose
    return (p.position.x, p.position.y, quaternion_to_yaw(
        (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)))


class EkfSlamNode(object):
    """Holds every ROS contact of the EKF-SLAM node; the maths is in EkfSlamPipeline."""

    def __init__(self):
        self.cfg = get_params(NODE_DEFAULTS)
        filter_params = get_params(DEFAULTS)
        classes = None
        if self.cfg['filter_file']:
            classes = load_filter_classes(self.cfg['filter_file'])
            rospy.loginfo('turtlebotEKF: using %s from %s', ', '.join(sorted(classes)),
                          self.cfg['filter_file'])
        self.filter = EkfSlamPipeline(filter_params, classes, history=self.cfg['smoother'])
        self.smoothing = threading.Lock()   # one smoothing at a time
        # the pose after an odometry message stamped t is the pose at t + odom_delay
        self.delay = rospy.Duration.from_sec(float(self.filter.option('odom_delay')))
        self.saved_updates = None
        self._load_map()
        self.lock = threading.Lock()
        self.drops = DropCounter('turtlebotEKF')
        self.last_odom = None          # last input Odometry message used
        self.last_path_t = None
        self.path = Path()
        self.path.header.frame_id = self.cfg['map_frame']
        self.reported = self.filter.counters()
        self._advertise()
        self.diagnostics = Diagnostics('turtlebotEKF', self._counters, self.drops)
        self.monitor = InputMonitor([('odom', self.cfg['odom_rate_min']),
                                     ('correctedPosition', self.cfg['markers_rate_min'])],
                                    self.cfg['max_clock_lead'], self.cfg['max_stamp_delay'])
        self.sub_odom = rospy.Subscriber('odom', Odometry, self.on_odom, queue_size=100)
        self.sub_markers = rospy.Subscriber('correctedPosition', PointArray, self.on_markers,
                                            queue_size=20)

    def _load_map(self):
        """Start from ``~map_file`` when it exists (and ``~load_map``); a bad file is logged
        and the node starts with an empty map."""
        path = self.cfg['map_file']
        if not (path and self.cfg['load_map'] and os.path.exists(path)):
            return
        try:
            entries, _ = load_map(path)
        except MapFileError as err:
            rospy.logerr('turtlebotEKF: %s: starting with an empty map', err)
            return
        self.filter.set_prior_map(entries)
        rospy.loginfo('turtlebotEKF: starting on the %d landmarks of %s (ids %s)',
                      len(entries), path, sorted(entries))

    def _advertise(self):
        """Publishers, the tf broadcaster, the map-saving and smoothing timers, the service."""
        self.pub_pose = rospy.Publisher('~pose', Odometry, queue_size=10)
        self.pub_path = rospy.Publisher('~path', Path, queue_size=1, latch=True)
        self.pub_landmarks = rospy.Publisher('~landmarks', MarkerArray, queue_size=1, latch=True)
        self.pub_map = rospy.Publisher('~map', LandmarkArray, queue_size=1, latch=True)
        self.tf_broadcaster = tf2_ros.TransformBroadcaster() if self.cfg['publish_tf'] else None
        if self.cfg['map_file']:
            # reset=True: a bag played in a loop moves /clock backwards; without it the
            # timer thread dies with ROSTimeMovedBackwardsException
            self.map_timer = rospy.Timer(rospy.Duration(float(self.cfg['map_save_period'])),
                                         lambda _: self._guarded(self.save_map), reset=True)
            rospy.on_shutdown(self.save_map)
        self.pub_path_smoothed = rospy.Publisher('~path_smoothed', Path, queue_size=1,
                                                 latch=True)
        self.pub_map_smoothed = rospy.Publisher('~map_smoothed', LandmarkArray, queue_size=1,
                                                latch=True)
        self.srv_smooth = rospy.Service('~smooth', Trigger, lambda _: self.smooth())
        if self.cfg['smoother'] and float(self.cfg['smoother_period']) > 0.0:
            self.smooth_timer = rospy.Timer(rospy.Duration(float(self.cfg['smoother_period'])),
                                            lambda _: self._guarded(self.smooth), reset=True)

    # -- callbacks -----------------------------------------------------------------------
    def on_odom(self, msg):
        t = msg.header.stamp.to_sec()
        tw = msg.twist.twist
        if self.monitor.receive('odom', msg, msg.header.stamp, msg.header.seq):
            return
        with self.lock:
            result = self.filter.on_odom(t, [tw.linear.x, tw.linear.y, tw.angular.z],
                                         odometry_pose(msg))
            self._report(result.status, 'odometry at %.3f s' % t)
            self._monitored('odom', result.status)
            if not result.status.used:
                return
            self.last_odom = msg
            applied = result.last_applied()
            if applied is not None:       # marker frames that were waiting for this odometry
                self._publish_map(rospy.Time.from_sec(applied))
            for frame in result.applied:
                self._report(frame.status, 'marker frame at %.3f s' % frame.stamp)
            self._publish_pose(msg.header.stamp + self.delay)
            if result.status is Status.RESET:
                self._publish_map(msg.header.stamp)   # the latched map would keep the old one
                if self.cfg['smoother']:
                    self._clear_smoothed(msg.header.stamp)

    def on_markers(self, msg):
        if not msg.points:
            self.drops.count('empty_frame', 'empty PointArray (no stamp, nothing to do)', 'info')
            return
        stamp = msg.points[0].position.header.stamp
        if self.monitor.receive('correctedPosition', msg, stamp, msg.points[0].position.header.seq):
            return
        markers, wrong = markers_from_points(msg, self.cfg['base_frame'])
        for mid, frame in wrong:
            self.drops.count('wrong_frame', 'marker %d in frame %r, expected %r'
                             % (mid, frame, self.cfg['base_frame']))
        with self.lock:
            result = self.filter.on_markers(stamp.to_sec(), markers)
            self._report(result.status, 'marker frame at %.3f s' % stamp.to_sec())
            self._monitored('correctedPosition', result.status)
            if result.status is Status.OK:
                self._publish_map(stamp)
                self._publish_pose(self._pose_stamp(stamp))

    def _monitored(self, topic, status):
        """Tell the input monitor whether the filter used the message."""
        if status.used or status is Status.QUEUED:
            self.monitor.use(topic)
        else:
            self.monitor.refuse(topic, status.value)

    def _pose_stamp(self, frame_stamp):
        """Stamp of the pose after a frame: the newest odometry's (or the frame's when it is
        newer), as that message's own stamp — a round trip through a float second moves a
        stamp by up to a microsecond."""
        t_pose = self.filter.pose_time()
        if t_pose == self.last_odom.header.stamp.to_sec() + self.delay.to_sec():
            return self.last_odom.header.stamp + self.delay
        if t_pose == frame_stamp.to_sec():
            return frame_stamp
        return rospy.Time.from_sec(t_pose)

    def _report(self, status, what):
        """Log a reset, count a dropped message and the filter counters that grew."""
        if status is Status.RESET:
            rospy.logwarn('turtlebotEKF: time jumped backwards (%s): bag restarted? '
                          'filter reset to its initial state', what)
            self.path.poses = []
        elif status in STATUS_TEXT:
            self.drops.count(status.value, STATUS_TEXT[status] % what)
        counters = self.filter.counters()
        for key, n in counters.items():
            if key in COUNTER_TEXT and n > self.reported.get(key, 0):
                self.drops.count(key, '%s (%s)' % (COUNTER_TEXT[key], what))
        self.reported = counters

    # -- outputs -------------------------------------------------------------------------
    def _publish_pose(self, stamp):
        pose, cov = self.filter.pose()
        msg = pose_msg(stamp, self.cfg['map_frame'], self.cfg['base_frame'], pose, cov,
                       *self.filter.velocity_estimate())
        self.pub_pose.publish(msg)
        t = stamp.to_sec()
        if self.last_path_t is None or t - self.last_path_t >= self.cfg['path_period'] \
                or t < self.last_path_t:
            self.last_path_t = t
            ps = PoseStamped()
            ps.header = msg.header
            ps.pose = msg.pose.pose
            self.path.poses.append(ps)
            del self.path.poses[:-int(self.cfg['path_max_length'])]
            self.path.header.stamp = stamp
            self.pub_path.publish(self.path)
        if self.tf_broadcaster is not None and self.last_odom is not None:
            self._publish_map_to_odom(stamp, pose)

    def _publish_map_to_odom(self, stamp, pose):
        map_odom = se2_compose(pose, se2_inverse(np.array(odometry_pose(self.last_odom))))
        tf = TransformStamped()
        tf.header.stamp = stamp
        tf.header.frame_id = self.cfg['map_frame']
        tf.child_frame_id = self.cfg['odom_frame']
        tf.transform.translation.x, tf.transform.translation.y = map_odom[0], map_odom[1]
        r = tf.transform.rotation
        r.x, r.y, r.z, r.w = yaw_to_quaternion(map_odom[2])
        self.tf_broadcaster.sendTransform(tf)

    def _publish_map(self, stamp):
        arr = map_msg(stamp, self.cfg['map_frame'], self.filter.map_entries())
        self.pub_map.publish(arr)
        self.pub_landmarks.publish(landmark_marker_array(stamp, self.cfg['map_frame'], arr))

    def _counters(self):
        with self.lock:
            out = self.filter.counters()
            out['landmarks'] = self.filter.landmark_count()
        return dict(out)

    def save_map(self):
        """Write the map to ``~map_file`` when it changed since the last write."""
        with self.lock:
            updates = (self.filter.counters()['updates'], self.filter.landmark_count())
            if updates == self.saved_updates or not self.filter.landmark_count():
                return
            entries, stamp = self.filter.map_entries(), self.filter.odom_time() or 0.0
        try:
            save_map(self.cfg['map_file'], entries, stamp, self.cfg['map_frame'])
            self.saved_updates = updates
        except (IOError, OSError) as err:
            self.drops.count('map_not_saved', 'cannot write %s (%s)' % (self.cfg['map_file'], err))

    def smooth(self):
        """Smooth the run so far and publish it (the ``~smooth`` service, the timer).

        The history is copied under the filter's lock and solved outside it, so odometry
        and markers keep flowing. Returns a std_srvs/TriggerResponse.
        """
        if not self.cfg['smoother']:
            return TriggerResponse(False, 'smoothing is off: start turtlebotEKF with '
                                          '~smoother:=true')
        if not self.smoothing.acquire(False):
            return TriggerResponse(False, 'a smoothing is already running')
        try:
            with self.lock:
                if not self.filter.history_length():
                    return TriggerResponse(False, 'nothing to smooth yet (no odometry)')
                snapshot = self.filter.history_snapshot()
            return self._smooth_snapshot(snapshot)
        finally:
            self.smoothing.release()

    def _smooth_snapshot(self, snapshot):
        t0 = time.time()
        try:
            run = self.filter.smooth(float(self.cfg['smoother_key_spacing']), snapshot=snapshot)
        except Exception as err:   # noqa: BLE001 -- a failed smoothing must not kill the node
            self.drops.count('smoothing_failed', 'smoothing failed: %r' % (err,))
            return TriggerResponse(False, 'smoothing failed: %r' % (err,))
        self._publish_smoothed(run)
        st = run.stats
        text = ('smoothed %.1f s: %d keys, %d landmarks, %d sightings (%d outside the gate) '
                'in %.2f s' % (run.key_t[-1] - run.key_t[0], st['keys'], st['landmarks'],
                               st['sightings'], st['dropped'], time.time() - t0))
        rospy.loginfo('turtlebotEKF: %s', text)
        return TriggerResponse(True, text)

    def _guarded(self, fn):
        """Run a timer's job; an exception is logged and counted, never the end of the
        timer's thread (rospy.Timer does not catch)."""
        try:
            fn()
        except Exception as err:   # noqa: BLE001 -- anything: the timer must go on
            self.drops.count('timer_error', '%s failed: %r' % (getattr(fn, '__name__', fn), err))
            rospy.logerr('turtlebotEKF: %s failed: %r', getattr(fn, '__name__', fn), err)

    def _clear_smoothed(self, stamp):
        """After a reset the latched smoothed path and map belong to the old run."""
        self.pub_path_smoothed.publish(path_msg(stamp, self.cfg['map_frame'], ()))
        self.pub_map_smoothed.publish(landmark_array(stamp, self.cfg['map_frame'], ()))

    def _publish_smoothed(self, run):
        frame = self.cfg['map_frame']
        stamp = rospy.Time.from_sec(float(run.key_t[-1]))
        self.pub_path_smoothed.publish(path_msg(stamp, frame, (
            (rospy.Time.from_sec(float(t)), p) for t, p in zip(run.key_t, run.key_pose))))
        self.pub_map_smoothed.publish(smoothed_map_msg(stamp, frame, run))

    def spin(self):
        rospy.spin()
        rospy.loginfo('turtlebotEKF: %d landmarks; counters: %s; drops: %s',
                      self.filter.landmark_count(),
                      ', '.join('%s=%d' % kv for kv in self.filter.counters().items()),
                      self.drops.summary())


def main():
    rospy.init_node('turtlebotEKF')
    try:
        node = EkfSlamNode()
    except (ValueError, IOError, OSError, SyntaxError) as err:
        rospy.logfatal('turtlebotEKF: %s', err)
        raise SystemExit(1)
    node.spin()
