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
    trajectory and map re-estimated from all the data (:mod:`smoother`; on the MRCLAM data it
    halves the EKF's trajectory error). Memory grows with the run (measured: ~270 bytes per
    odometry message, ~600 per marker frame + ~300 per sighting: ~110 MB an hour at 50 Hz
    odometry and 15 Hz frames of two markers); the EKF's own outputs do not change.
~smoother_period : float, 0.0
    With ``~smoother``: seconds between two automatic smoothings (in a background thread;
    0 = only on request, see the ``~smooth`` service). Each smoothing solves the whole run
    again: measured ~0.5 s of one core per minute of a 15 Hz TurtleBot run (150 s: 1.3 s),
    ~6 s for a 15-minute MRCLAM run; its memory peak grows with keys × landmarks
    (~0.4 GB for an hour at 15 Hz with 30 landmarks).
~smoother_key_spacing : float, 1.0
    Seconds, the longest interval between two key poses of the smoother (keys sit on
    odometry stamps: a single odometry interval longer than this is not split).
~filter_file : str, ''
    A Python file defining ``TurtlebotVelocityEkf``, ``VelocityIntegrator`` and/or
    ``TurtlebotEkfSlam`` (a student's practice); the classes found replace the package's.
~<every key of ekf_pipeline.DEFAULTS>
    The filter's noise values, initial covariances, gate probability and timing rules.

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
    WARN while something is being dropped.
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
import math
import os
import threading
import time

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import Point, PoseStamped, TransformStamped
from nav_msgs.msg import Odometry, Path
from std_srvs.srv import Trigger, TriggerResponse
from visualization_msgs.msg import Marker, MarkerArray

from ar_markers_correction.msg import Landmark, LandmarkArray, PointArray

from ar_markers_correction.core.pipeline import DEFAULTS, EkfSlamPipeline
from ar_markers_correction.filters.gating import chi2_threshold
from ar_markers_correction.core.map_file import MapFileError, load_map, save_map
from ar_markers_correction.nodes.ros_util import Diagnostics, DropCounter, get_params
from ar_markers_correction.core.transforms import quaternion_to_yaw, se2_compose, se2_inverse, yaw_to_quaternion

NODE_DEFAULTS = {
    'map_frame': 'map',
    'base_frame': 'base_link',
    'odom_frame': 'odom_noise',
    'publish_tf': False,
    'path_period': 0.2,
    'path_max_length': 20000,
    'filter_file': '',
    'map_file': '',
    'map_save_period': 10.0,
    'load_map': True,
    'smoother': False,
    'smoother_period': 0.0,
    'smoother_key_spacing': 1.0,
}
#: Filter counters that deserve a (throttled) warning when they grow.
COUNTER_TEXT = {
    'gated': 'marker rejected by the chi2 gate',
    'refused': 'marker update refused by the filter (non-finite result)',
    'markers_non_finite': 'marker with non-finite values dropped',
    'markers_unmatched': 'marker frame dropped: no odometry reached its stamp in time',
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
        raise ValueError('filter_file %r defines none of %s' % (path, ', '.join(FILTER_CLASS_NAMES)))
    return found


def ellipse_points(mean, cov, probability=0.95, n=36):
    """Points (n+1, 2) of the ``probability`` confidence ellipse of a 2-D Gaussian."""
    k = math.sqrt(chi2_threshold(probability, 2))
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    vals = np.maximum(vals, 0.0)
    t = np.linspace(0.0, 2.0 * math.pi, n + 1)
    circle = np.vstack([np.cos(t), np.sin(t)])
    return (vecs.dot(np.diag(k * np.sqrt(vals))).dot(circle)).T + np.asarray(mean)[None, :]


LANDMARK_COLOR = (1.0, 0.1, 0.8, 1.0)   # magenta (r, g, b, a) of the landmark cylinders and ellipses


def landmark_markers(stamp, frame, mid, mean, cov):
    """The three rviz markers of landmark ``mid``: cylinder, id label beside it, 95 % ellipse.

    ``mean`` (2,) and ``cov`` (2, 2) are the landmark's estimate in ``frame``; the markers use
    the namespaces 'landmarks', 'labels' and 'ellipses', each with ``id = mid``.
    """
    def base(ns, kind):
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = frame
        m.ns, m.id, m.type, m.action = ns, int(mid), kind, Marker.ADD
        m.pose.orientation.w = 1.0
        return m
    mean = np.asarray(mean, dtype=float)
    cov = np.asarray(cov, dtype=float)
    body = base('landmarks', Marker.CYLINDER)
    body.pose.position.x, body.pose.position.y, body.pose.position.z = float(mean[0]), float(mean[1]), 0.1
    body.scale.x = body.scale.y = 0.12
    body.scale.z = 0.2
    body.color.r, body.color.g, body.color.b, body.color.a = LANDMARK_COLOR
    label = base('labels', Marker.TEXT_VIEW_FACING)
    # beside the cylinder (up-right in a top-down view), not on it: the text would hide it
    label.pose.position.x, label.pose.position.y = float(mean[0]) + 0.1, float(mean[1]) + 0.1
    label.pose.position.z = 0.35
    label.scale.z = 0.15
    label.color.r = label.color.g = label.color.b = label.color.a = 1.0
    label.text = str(mid)
    ring = base('ellipses', Marker.LINE_STRIP)
    ring.scale.x = 0.015
    ring.color.r, ring.color.g, ring.color.b, ring.color.a = LANDMARK_COLOR
    ring.points = [Point(float(x), float(y), 0.01) for x, y in ellipse_points(mean, cov)]
    return [body, label, ring]


def pose_msg(stamp, frame, child_frame, pose, cov, vel, vcov):
    """nav_msgs/Odometry of a planar pose (3,) + covariance (3, 3) and twist + covariance."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.child_frame_id = child_frame
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pose[0]), float(pose[1])
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = yaw_to_quaternion(pose[2])
    msg.pose.covariance = _planar_covariance(cov)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(vel[0]), float(vel[1])
    msg.twist.twist.angular.z = float(vel[2])
    msg.twist.covariance = _planar_covariance(vcov)
    return msg


def _landmark_array(stamp, frame, entries):
    """LandmarkArray of ``(id, mean (2,), cov (2, 2), observations)`` entries."""
    arr = LandmarkArray()
    arr.header.stamp = stamp
    arr.header.frame_id = frame
    for mid, mean, cov, n in entries:
        l = Landmark()
        l.id = int(mid)
        l.position.x, l.position.y = float(mean[0]), float(mean[1])
        l.covariance = [float(v) for v in np.asarray(cov).reshape(-1)]
        l.observations = int(n)
        arr.landmarks.append(l)
    return arr


def landmark_array_msg(stamp, frame, pipeline):
    """ar_markers_correction/LandmarkArray of the map of an :class:`EkfSlamPipeline`."""
    return _landmark_array(stamp, frame, (
        (mid, mean, cov, pipeline.observations[s])
        for s, (mid, (mean, cov)) in enumerate(pipeline.landmarks().items())))


def smoothed_map_msg(stamp, frame, run):
    """LandmarkArray of a :class:`smoother.SmoothedRun`'s map (``observations``: the
    sightings inside the smoother's gate)."""
    return _landmark_array(stamp, frame, (
        (mid, mean, cov, run.observations.get(int(mid), 0))
        for mid, (mean, cov) in run.landmarks.items()))


def markers_from_points(msg, base_frame):
    """The pipeline's marker list from a PointArray: ``([(id, xy, cov)], [bad frames])``.

    A point whose frame is not ``base_frame`` is left out and its frame reported.
    """
    markers, wrong = [], []
    for p in msg.points:
        frame = p.position.header.frame_id.lstrip('/')
        if frame != base_frame:
            wrong.append((p.id, frame))
            continue
        sx, sy = p.deviation.point.x, p.deviation.point.y
        markers.append((p.id, [p.position.point.x, p.position.point.y],
                        np.diag([sx * sx, sy * sy])))
    return markers, wrong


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
        self.delay = rospy.Duration.from_sec(float(self.filter.params['odom_delay']))
        self.saved_updates = None
        if self.cfg['map_file'] and self.cfg['load_map'] and os.path.exists(self.cfg['map_file']):
            try:
                entries, _ = load_map(self.cfg['map_file'])
            except MapFileError as err:
                rospy.logerr('turtlebotEKF: %s: starting with an empty map', err)
            else:
                self.filter.set_prior_map(entries)
                rospy.loginfo('turtlebotEKF: starting on the %d landmarks of %s (ids %s)',
                              len(entries), self.cfg['map_file'], sorted(entries))
        self.lock = threading.Lock()
        self.drops = DropCounter('turtlebotEKF')
        self.last_odom = None          # last input Odometry message
        self.last_path_t = None
        self.path = Path()
        self.path.header.frame_id = self.cfg['map_frame']
        self.reported = dict(self.filter.counters)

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
        self.diagnostics = Diagnostics('turtlebotEKF', self._counters, self.drops)
        self.sub_odom = rospy.Subscriber('odom', Odometry, self.on_odom, queue_size=100)
        self.sub_markers = rospy.Subscriber('correctedPosition', PointArray, self.on_markers,
                                            queue_size=20)

    # -- callbacks -----------------------------------------------------------------------
    def on_odom(self, msg):
        t = msg.header.stamp.to_sec()
        tw = msg.twist.twist
        q = msg.pose.pose.orientation
        pose = (msg.pose.pose.position.x, msg.pose.pose.position.y,
                quaternion_to_yaw((q.x, q.y, q.z, q.w)))
        with self.lock:
            status = self.filter.on_odom(t, [tw.linear.x, tw.linear.y, tw.angular.z], pose)
            self._report(status, 'odometry at %.3f s' % t)
            if status in ('ok', 'first', 'reset'):
                self.last_odom = msg
                applied = [st for st, res in self.filter.frames_applied if res == 'ok']
                if applied:       # marker frames that were waiting for this odometry
                    self._publish_map(rospy.Time.from_sec(applied[-1]))
                for st, res in self.filter.frames_applied:
                    self._report(res, 'marker frame at %.3f s' % st)
                self._publish_pose(msg.header.stamp + self.delay)
            if status == 'reset':
                self._publish_map(msg.header.stamp)   # the latched map would keep the old one
                if self.cfg['smoother']:
                    self._clear_smoothed(msg.header.stamp)

    def on_markers(self, msg):
        if not msg.points:
            self.drops.count('empty_frame', 'empty PointArray (no stamp, nothing to do)', 'info')
            return
        stamp = msg.points[0].position.header.stamp
        markers, wrong = markers_from_points(msg, self.cfg['base_frame'])
        for mid, frame in wrong:
            self.drops.count('wrong_frame', 'marker %d in frame %r, expected %r'
                             % (mid, frame, self.cfg['base_frame']))
        with self.lock:
            status = self.filter.on_markers(stamp.to_sec(), markers)
            self._report(status, 'marker frame at %.3f s' % stamp.to_sec())
            if status == 'ok':
                self._publish_map(stamp)
                # the corrected pose is the one at the newest odometry, not at the image
                # (or at the image when it is newer); with that message's own stamp: a
                # round trip through a float second moves a stamp by up to a microsecond
                t_pose = self.filter.t_integrated
                if t_pose == self.last_odom.header.stamp.to_sec() + self.delay.to_sec():
                    self._publish_pose(self.last_odom.header.stamp + self.delay)
                elif t_pose == stamp.to_sec():
                    self._publish_pose(stamp)
                else:
                    self._publish_pose(rospy.Time.from_sec(t_pose))

    def _report(self, status, what):
        messages = {
            'stale': 'dropped %s: older than what was already processed' % what,
            'non_finite': 'dropped %s: non-finite values' % what,
            'too_old': 'dropped %s: older than the last odometry by more than max_marker_age' % what,
            'no_odom': 'dropped %s: no odometry received yet' % what,
        }
        if status == 'reset':
            rospy.logwarn('turtlebotEKF: time jumped backwards (%s): bag restarted? '
                          'filter reset to its initial state', what)
            self.path.poses = []
        elif status in messages:
            self.drops.count(status, messages[status])
        for key, n in self.filter.counters.items():
            if key in COUNTER_TEXT and n > self.reported.get(key, 0):
                self.drops.count(key, '%s (%s)' % (COUNTER_TEXT[key], what))
        self.reported = dict(self.filter.counters)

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
        op = self.last_odom.pose.pose
        odom_base = np.array([op.position.x, op.position.y, quaternion_to_yaw(
            (op.orientation.x, op.orientation.y, op.orientation.z, op.orientation.w))])
        map_odom = se2_compose(pose, se2_inverse(odom_base))
        tf = TransformStamped()
        tf.header.stamp = stamp
        tf.header.frame_id = self.cfg['map_frame']
        tf.child_frame_id = self.cfg['odom_frame']
        tf.transform.translation.x, tf.transform.translation.y = map_odom[0], map_odom[1]
        r = tf.transform.rotation
        r.x, r.y, r.z, r.w = yaw_to_quaternion(map_odom[2])
        self.tf_broadcaster.sendTransform(tf)

    def _publish_map(self, stamp):
        arr = landmark_array_msg(stamp, self.cfg['map_frame'], self.filter)
        clear = Marker()               # rviz drops what is no longer in the map (a reset)
        clear.header.stamp = stamp
        clear.header.frame_id = self.cfg['map_frame']
        clear.action = Marker.DELETEALL
        markers = MarkerArray(markers=[clear])
        for l in arr.landmarks:
            markers.markers.extend(self._landmark_markers(
                stamp, l.id, (l.position.x, l.position.y), np.reshape(l.covariance, (2, 2))))
        self.pub_map.publish(arr)
        self.pub_landmarks.publish(markers)

    def _landmark_markers(self, stamp, mid, mean, cov):
        return landmark_markers(stamp, self.cfg['map_frame'], mid, mean, cov)

    def _counters(self):
        with self.lock:
            out = list(self.filter.counters.items())
            out.append(('landmarks', len(self.filter.ids)))
        return dict(out)

    def save_map(self):
        """Write the map to ``~map_file`` when it changed since the last write."""
        with self.lock:
            updates = (self.filter.counters['updates'], len(self.filter.ids))
            if updates == self.saved_updates or not self.filter.ids:
                return
            entries, stamp = self.filter.map_entries(), self.filter.t_odom or 0.0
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
                if self.filter.history is None or not len(self.filter.history):
                    return TriggerResponse(False, 'nothing to smooth yet (no odometry)')
                snapshot = self.filter.history_snapshot()
            t0 = time.time()
            try:
                run = self.filter.smooth(float(self.cfg['smoother_key_spacing']),
                                         snapshot=snapshot)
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
        finally:
            self.smoothing.release()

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
        path = Path()
        path.header.stamp = stamp
        path.header.frame_id = self.cfg['map_frame']
        self.pub_path_smoothed.publish(path)
        self.pub_map_smoothed.publish(_landmark_array(stamp, self.cfg['map_frame'], ()))

    def _publish_smoothed(self, run):
        frame = self.cfg['map_frame']
        stamp = rospy.Time.from_sec(float(run.key_t[-1]))
        path = Path()
        path.header.stamp = stamp
        path.header.frame_id = frame
        for t, p in zip(run.key_t, run.key_pose):
            ps = PoseStamped()
            ps.header.stamp = rospy.Time.from_sec(float(t))
            ps.header.frame_id = frame
            ps.pose.position.x, ps.pose.position.y = float(p[0]), float(p[1])
            o = ps.pose.orientation
            o.x, o.y, o.z, o.w = yaw_to_quaternion(float(p[2]))
            path.poses.append(ps)
        self.pub_path_smoothed.publish(path)
        self.pub_map_smoothed.publish(smoothed_map_msg(stamp, frame, run))

    def spin(self):
        rospy.spin()
        rospy.loginfo('turtlebotEKF: %d landmarks; counters: %s; drops: %s',
                      len(self.filter.ids),
                      ', '.join('%s=%d' % kv for kv in self.filter.counters.items()),
                      self.drops.summary())


def _planar_covariance(cov3):
    """Row-major 6x6 ROS covariance from a (3, 3) covariance of (x, y, yaw)."""
    out = np.zeros((6, 6))
    idx = [0, 1, 5]
    out[np.ix_(idx, idx)] = cov3
    out[2, 2] = out[3, 3] = out[4, 4] = 1e-9
    return [float(v) for v in out.reshape(-1)]


def main():
    rospy.init_node('turtlebotEKF')
    try:
        node = EkfSlamNode()
    except (ValueError, IOError, OSError, SyntaxError) as err:
        rospy.logfatal('turtlebotEKF: %s', err)
        raise SystemExit(1)
    node.spin()
