"""ROS wrapper of the EKF-SLAM pipeline: the thesis' ``RosFilter`` (node ``turtlebotEKF.py``).

ROS Parameters (defaults in ``config/ekf.yaml``)
-----------------------------------------------
~map_frame : str, 'map'
    Frame of the estimate (REP 105 ``map``).
~base_frame : str, 'base_link'
    Robot frame; the corrected markers must be expressed in it (``base_footprint`` on the
    Kobuki, ``launch/robot.launch``).
~odom_frame : str, 'odom_noise'
    Frame of the input odometry, the child of ``map`` when ``~publish_tf`` is true.
~publish_tf : bool, False
    Publish ``map → odom_frame`` (REP 105) so that ``odom_frame → base_frame`` from the
    odometry source completes the tree (``robot.launch`` turns it on). Off by default: the
    thesis' rviz view shows the ground truth and the noisy odometry in their own frames next
    to the estimate. One transform per published pose, computed from that pose and the
    odometry message it is stamped with. Meant for odometry without a command delay: with
    ``odom_delay`` ≠ 0 (MRCLAM's commands) the transform pairs the pose at ``t +
    odom_delay`` with the odometry pose at ``t``, so ``map → base_frame`` through it is off
    by the motion during the delay.
~transform_tolerance : float, 0.1
    Seconds ``map → odom_frame`` is future-dated: stamped with its pose's stamp plus this (as
    AMCL does), so that a consumer looking up ``map → base_frame`` at the newest odometry's
    stamp finds it without extrapolating. The price: at a stamp between two poses the
    transform is the one of ``transform_tolerance`` s earlier (0 makes tf equal ``~pose``
    exactly at its stamps).
~initialpose_topic : str, 'initialpose'
    Topic of the pose resets (resolved in the node's namespace: ``/initialpose``, where
    rviz's "2D Pose Estimate" publishes).
~pose_on_frame : bool, False
    When a marker frame is applied to the state of the newest odometry message (a frame that
    arrives after the odometry of its stamp: the usual case live), publish ``~pose`` and
    ``~pose_with_covariance`` again at once, with the corrected estimate and the same stamp
    (the newest odometry's), instead of letting the correction wait for the next odometry
    message (0-20 ms at 50 Hz). robot_localization's ``permit_corrected_publication``; off by
    default as there: a consumer then sees two poses with one stamp. ``tf`` and ``~path`` get
    no second entry (tf2 refuses a repeated stamp, TF_REPEATED_DATA): they take the correction
    with the next odometry. Counted ``poses_on_frame`` on ``/diagnostics``.
~path_period : float, 0.2
    Seconds between two poses appended to ``~path``; ``~path_max_length`` (int, 20000) caps it.
~map_file : str, ''
    A YAML file (``map_file`` format, with the landmarks' joint covariance) the landmark map
    is saved to every ``~map_save_period`` s (float, 10.0) and at shutdown, atomically, in
    ``mode: slam``; with ``~load_map`` (bool, True) a node that starts and finds it starts
    from that map (relocalising with ``relocalization_sigma``), so a restart loses nothing.
    In ``mode: localization`` it is the map localized on, and never written but by
    ``~save_map``. '' = off. A bad file is logged as an error and the node starts with an
    empty map (in localization mode: no map, never localized).
~smoother : bool, False
    Record the run (``EkfSlamPipeline(history=True)``) so that it can be smoothed: the whole
    trajectory and map re-estimated from all the data (:mod:`smoother`). Memory grows with
    the run (``docs/decisions.md`` "Smoothing a run"); the EKF's own outputs do not change.
    ``mode: slam`` only (in localization mode an error is logged and it stays off).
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
initialpose (geometry_msgs/PoseWithCovarianceStamped), ``~initialpose_topic``
    The robot is here now: x, y, yaw and their covariance (entries 0, 1, 5 of the 6 × 6);
    the map is kept (:meth:`EkfSlamPipeline.set_pose`). A message in another frame than
    ``~map_frame``, non-finite or with a covariance that is not positive definite is refused
    (logged, counted ``initialpose_refused``).

Publishers
----------
/diagnostics (diagnostic_msgs/DiagnosticArray), 1 Hz
    Its counters: the filter's counters (updates, gated, ...), landmarks, dropped by reason;
    WARN while something is being dropped, and while not localized (with the reason). Per
    input (``input_monitor``): ERROR while every message is refused, WARN on refusals, sequence
    gaps (lost messages) and a rate below ``~odom_rate_min`` / ``~markers_rate_min``; its rate
    and stamp delay. Latency (``latency_monitor``, the last ``~latency_window`` messages):
    p50 / p99 / max of a marker frame's stamp to the first ``~pose`` after it was applied, and
    of an odometry stamp to its ``~pose``.
~pose (nav_msgs/Odometry)
    Robot pose in ``~map_frame`` with its covariance (x, y, yaw filled; z, roll, pitch
    fixed by the planar model: 1e-9) and the filtered twist with its covariance. One per
    odometry message (a marker frame's update shows in the next one; with ``~pose_on_frame``
    also one at once, at the same stamp), stamped with the time it refers to: the odometry's
    stamp + ``odom_delay`` (0 by default). None while not localized (``mode: localization``).
~pose_with_covariance (geometry_msgs/PoseWithCovarianceStamped)
    The same pose, for AMCL-style consumers.
/tf ``~map_frame`` → ``~odom_frame``
    With ``~publish_tf``: one per pose, stamped ``~transform_tolerance`` after it.
~path (nav_msgs/Path)
~landmarks (visualization_msgs/MarkerArray)
    Per landmark: a cylinder at the estimate, its id as text, its 95 % covariance ellipse.
    Built only while someone subscribes (a new subscriber gets the latest map's at once).
~map (ar_markers_correction/LandmarkArray, latched)
    Ids, estimates and covariances of the landmarks, for tools.
~path_smoothed (nav_msgs/Path, latched), ~map_smoothed (LandmarkArray, latched)
    With ``~smoother``: after each smoothing, the smoothed key poses (every marker frame and
    fillers every ``~smoother_key_spacing`` s) and the smoothed map; emptied on a reset.

Services
--------
~reset (std_srvs/Trigger)
    Back to the initial state (the map of ``~map_file`` as loaded, or none; the next
    odometry is the start).
~set_pose (ar_markers_correction/SetPose)
    As ``initialpose``; the response says whether the pose was taken, and why not.
~save_map (std_srvs/Trigger)
    Write the map (with its joint covariance) to ``~map_file`` now, in either mode;
    ``success`` False with the reason when ``~map_file`` is '' or the map is empty.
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
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from std_srvs.srv import Trigger, TriggerResponse
from visualization_msgs.msg import MarkerArray

from ar_markers_correction.msg import LandmarkArray, PointArray
from ar_markers_correction.srv import SetPose, SetPoseResponse
from ar_markers_correction.core.map_file import MapFileError, load_saved_map, save_map
from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.pipeline import DEFAULTS, EkfSlamPipeline
from ar_markers_correction.core.transforms import quaternion_to_yaw, se2_compose, se2_inverse
from ar_markers_correction.nodes.messages import (landmark_array, landmark_marker_array,
                                                  map_msg, markers_from_points, path_msg,
                                                  planar_pose_of, pose_msg,
                                                  pose_with_covariance_msg, smoothed_map_msg,
                                                  transform_msg)
from ar_markers_correction.nodes import params
from ar_markers_correction.nodes.input_monitor import InputMonitor
from ar_markers_correction.nodes.latency_monitor import LatencyMonitor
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
    Status.TOO_OLD: 'dropped %s: older than the kept history (max_marker_age behind the last '
                    'odometry, or before a reset / set pose)',
    Status.NO_ODOM: 'dropped %s: no odometry received yet',
    Status.IMPLAUSIBLE: 'dropped %s: twist beyond max_linear_speed / max_angular_speed',
    Status.ZERO_STAMP: 'dropped %s: zero stamp after non-zero ones',
    Status.FUTURE: 'dropped %s: stamp too far ahead of the newest accepted one',
}
FILTER_CLASS_NAMES = ('TurtlebotVelocityEkf', 'VelocityIntegrator', 'TurtlebotEkfSlam')
#: The latency stages on /diagnostics: a marker frame's (image) stamp to the first pose
#: published after the frame was applied, an odometry stamp to its pose.
DETECTION_TO_POSE, ODOM_TO_POSE = 'detection stamp to pose', 'odometry stamp to pose'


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


class _OnSubscribe(rospy.SubscribeListener):
    """Calls ``fn()`` when a subscriber connects."""

    def __init__(self, fn):
        super(_OnSubscribe, self).__init__()
        self.fn = fn

    def peer_subscribe(self, topic_name, topic_publish, peer_publish):
        self.fn()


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
        self.localization = filter_params['mode'] == 'localization'
        if self.localization and self.cfg['smoother']:
            rospy.logerr('turtlebotEKF: ~smoother is for mode slam: off in mode localization')
            self.cfg['smoother'] = False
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
        self.tolerance = rospy.Duration.from_sec(float(self.cfg['transform_tolerance']))
        self.tf_stamp = None           # stamp of the last map -> odom's pose
        self.poses_on_frame = 0        # poses published again by ~pose_on_frame
        self._advertise()
        self.diagnostics = Diagnostics('turtlebotEKF', self._counters, self.drops,
                                       warning=self._not_localized)
        self.monitor = InputMonitor([('odom', self.cfg['odom_rate_min']),
                                     ('correctedPosition', self.cfg['markers_rate_min'])],
                                    self.cfg['max_clock_lead'], self.cfg['max_stamp_delay'])
        self.latency = LatencyMonitor((DETECTION_TO_POSE, ODOM_TO_POSE),
                                      self.cfg['latency_window'], self.monitor.updater)
        self.frames_applied = self.latency.awaiting(DETECTION_TO_POSE, self.cfg['latency_window'])
        self.sub_odom = rospy.Subscriber('odom', Odometry, self.on_odom, queue_size=100)
        self.sub_markers = rospy.Subscriber('correctedPosition', PointArray, self.on_markers,
                                            queue_size=20)
        self.sub_initialpose = rospy.Subscriber(self.cfg['initialpose_topic'],
                                                PoseWithCovarianceStamped, self.on_initialpose,
                                                queue_size=5)

    def _load_map(self):
        """Start from ``~map_file`` when it exists (and ``~load_map``); a bad file is logged
        and the node starts with an empty map."""
        path = self.cfg['map_file']
        if not (path and self.cfg['load_map'] and os.path.exists(path)):
            if self.localization:
                rospy.logerr('turtlebotEKF: mode localization needs a map: ~map_file %r %s',
                             path, 'is not set' if not path else 'does not exist')
            return
        try:
            saved = load_saved_map(path)
        except MapFileError as err:
            rospy.logerr('turtlebotEKF: %s: starting with an empty map', err)
            return
        self.filter.set_prior_map(saved.entries, saved.joint)
        rospy.loginfo('turtlebotEKF: %s on the %d landmarks of %s (ids %s)',
                      'localizing' if self.localization else 'starting', len(saved.entries),
                      path, sorted(saved.entries))

    def _advertise(self):
        """Publishers, the tf broadcaster, the map-saving and smoothing timers, the service."""
        # 1 s at 50 Hz: a consumer that falls behind for a moment loses nothing
        self.pub_pose = rospy.Publisher('~pose', Odometry, queue_size=50)
        self.pub_pose_cov = rospy.Publisher('~pose_with_covariance', PoseWithCovarianceStamped,
                                            queue_size=50)
        self.pub_path = rospy.Publisher('~path', Path, queue_size=1, latch=True)
        # the display's MarkerArray costs ~0.7 ms per landmark: built only while subscribed
        self.latest_map = None
        self.pub_landmarks = rospy.Publisher('~landmarks', MarkerArray, queue_size=1, latch=True,
                                             subscriber_listener=_OnSubscribe(self._landmarks))
        self.pub_map = rospy.Publisher('~map', LandmarkArray, queue_size=1, latch=True)
        self.tf_broadcaster = tf2_ros.TransformBroadcaster() if self.cfg['publish_tf'] else None
        if self.cfg['map_file'] and not self.localization:   # the lab's map stays as it is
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
        self.srv_reset = rospy.Service('~reset', Trigger, lambda _: self.reset())
        self.srv_save_map = rospy.Service('~save_map', Trigger, lambda _: self.save_map_now())
        self.srv_set_pose = rospy.Service('~set_pose', SetPose, self.on_set_pose)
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
                if frame.status is Status.OK:
                    self.frames_applied.used(frame.stamp)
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
                self.frames_applied.used(stamp.to_sec())
                # the pose after this update goes out with the next odometry: one map -> odom
                # per stamp, tf2 refuses a second one (TF_REPEATED_DATA); ~pose_on_frame
                # publishes ~pose again now, at the newest odometry's stamp
                if self.cfg['pose_on_frame'] and self.last_odom is not None:
                    self._publish_pose(self.last_odom.header.stamp + self.delay, again=True)
                self._publish_map(stamp)

    def _monitored(self, topic, status):
        """Tell the input monitor whether the filter used the message."""
        if status.used or status is Status.QUEUED:
            self.monitor.use(topic)
        else:
            self.monitor.refuse(topic, status.value)

    def on_initialpose(self, msg):
        """``initialpose``: refused messages are logged and counted, never latched."""
        ok, text = self.set_pose(msg)
        if not ok:
            self.drops.count('initialpose_refused', 'initial pose refused: %s' % text)
        else:
            rospy.loginfo('turtlebotEKF: %s', text)

    def on_set_pose(self, req):
        """The ``~set_pose`` service."""
        ok, text = self.set_pose(req.pose)
        if not ok:
            self.drops.count('initialpose_refused', 'set_pose refused: %s' % text)
        return SetPoseResponse(ok, text)

    def set_pose(self, msg):
        """Take the pose of a PoseWithCovarianceStamped; ``(taken, text)``."""
        if msg.header.frame_id != self.cfg['map_frame']:
            return False, 'frame %r, expected %r' % (msg.header.frame_id, self.cfg['map_frame'])
        pose, cov = planar_pose_of(msg.pose)
        with self.lock:
            try:
                self.filter.set_pose(pose, cov)
            except ValueError as err:
                return False, '%s (pose %s, covariance diagonal %s)' % (
                    err, np.round(pose, 4).tolist(), np.diag(cov).tolist())
        return True, 'pose set to x %.3f m, y %.3f m, yaw %.3f rad (sigma %s)' % (
            pose[0], pose[1], pose[2], np.round(np.sqrt(np.diag(cov)), 4).tolist())

    def reset(self):
        """The ``~reset`` service: the filter back to its initial state."""
        with self.lock:
            self.filter.reset()
            self.path.poses = []
            self.last_path_t = None
            stamp = rospy.Time.now()
            self._publish_map(stamp)
        if self.cfg['smoother']:
            self._clear_smoothed(stamp)
        rospy.logwarn('turtlebotEKF: reset on request: %d landmarks (the loaded map), '
                      'the next odometry is the start', self.filter.landmark_count())
        return TriggerResponse(True, 'reset: %d landmarks' % self.filter.landmark_count())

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
    def _publish_pose(self, stamp, again=False):
        """The pose at ``stamp`` on ``~pose``, ``~pose_with_covariance``, ``~path`` and tf;
        ``again``: the corrected pose of a stamp already published (``~pose_on_frame``), on
        the two pose topics only."""
        try:
            self._publish_pose_at(stamp, again)
        except rospy.ROSException:
            if not rospy.is_shutdown():     # publishers close at shutdown: not an error then
                raise

    def _publish_pose_at(self, stamp, again):
        estimate = self.filter.pose()
        if estimate is None:          # not localized: no pose, no tf (/diagnostics says why)
            return
        pose, cov = estimate
        msg = pose_msg(stamp, self.cfg['map_frame'], self.cfg['base_frame'], pose, cov,
                       *self.filter.velocity_estimate())
        self.pub_pose.publish(msg)
        self.frames_applied.published(rospy.get_time())
        self.pub_pose_cov.publish(pose_with_covariance_msg(msg))
        if again:
            self.poses_on_frame += 1
            return
        self.latency.since(ODOM_TO_POSE, stamp - self.delay)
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
        """``map → odom`` = pose ⊕ odometry pose⁻¹, future-dated by ``~transform_tolerance``.

        The first one (and the first after time went backwards) is also sent at the pose's
        own stamp, so that a lookup at that stamp does not extrapolate into the past."""
        map_odom = se2_compose(pose, se2_inverse(np.array(odometry_pose(self.last_odom))))
        frames = self.cfg['map_frame'], self.cfg['odom_frame']
        out = [transform_msg(stamp + self.tolerance, frames[0], frames[1], map_odom)]
        if self.tolerance > rospy.Duration(0) and (self.tf_stamp is None or stamp < self.tf_stamp):
            out.insert(0, transform_msg(stamp, frames[0], frames[1], map_odom))
        self.tf_stamp = stamp
        self.tf_broadcaster.sendTransform(out)

    def _publish_map(self, stamp):
        arr = map_msg(stamp, self.cfg['map_frame'], self.filter.map_entries())
        self.pub_map.publish(arr)
        self.latest_map = arr
        if self.pub_landmarks.get_num_connections() > 0:
            self._landmarks()

    def _landmarks(self):
        """Publish ``~landmarks`` of the latest map (also when a display subscribes)."""
        arr = self.latest_map
        if arr is not None:
            self.pub_landmarks.publish(landmark_marker_array(arr.header.stamp,
                                                             self.cfg['map_frame'], arr))

    def _counters(self):
        with self.lock:
            out = self.filter.counters()
            out['landmarks'] = self.filter.landmark_count()
            out['localized_now'] = int(self.filter.localized()[0])
            out['poses_on_frame'] = self.poses_on_frame
        return dict(out)

    def _not_localized(self):
        """'' when localized, else the reason (the WARN of /diagnostics)."""
        with self.lock:
            ok, reason = self.filter.localized()
        return '' if ok else 'not localized: %s' % reason

    def save_map(self):
        """Write the map to ``~map_file`` when it changed since the last write (the timer)."""
        self._write_map(only_if_changed=True)

    def save_map_now(self):
        """The ``~save_map`` service: write the map to ``~map_file`` now."""
        if not self.cfg['map_file']:
            return TriggerResponse(False, 'no ~map_file to write to')
        ok, text = self._write_map(only_if_changed=False)
        return TriggerResponse(ok, text)

    def _write_map(self, only_if_changed):
        """``(written, text)``; a write that fails is counted (``map_not_saved``)."""
        with self.lock:
            updates = (self.filter.counters()['updates'], self.filter.landmark_count())
            if not self.filter.landmark_count():
                return False, 'the map is empty: nothing to save'
            if only_if_changed and updates == self.saved_updates:
                return False, 'unchanged'
            entries, stamp = self.filter.map_entries(), self.filter.odom_time() or 0.0
            joint = self.filter.map_joint_covariance()
        path = self.cfg['map_file']
        try:
            save_map(path, entries, stamp, self.cfg['map_frame'], joint=joint)
        except (IOError, OSError, ValueError) as err:
            self.drops.count('map_not_saved', 'cannot write %s (%s)' % (path, err))
            return False, 'cannot write %s (%s)' % (path, err)
        self.saved_updates = updates
        return True, 'saved %d landmarks to %s' % (len(entries), path)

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
