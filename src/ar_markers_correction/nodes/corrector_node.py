"""ROS wrapper of the marker corrector (node ``ar_marker_corrector``, executable dataGetter.py).

ROS Parameters (defaults in ``config/corrector.yaml``)
-----------------------------------------------------
~accepted_ids : list of int, [16, ..., 23]
    ArUco ids kept; the others are counted as ``unknown_id``.
~max_range : float, 4.5
    Largest accepted corrected z (m).
~camera_frame : str, 'camera_aruco'
    Frame the detections are expressed in (the thesis overrides the image's frame with it).
~use_message_frame : bool, False
    Use each marker's ``header.frame_id`` instead of ``~camera_frame`` (when it is set).
~target_frame : str, 'base_link'
~calibration_file : str, ''
    Calibration YAML (``config/calibration_thesis.yaml`` format); '' = the thesis' values.
~correction : bool, True
    False keeps the deviation model but switches the bias surfaces off (for comparisons).
    ``~correction_enabled``, its deprecated name, is read (with a warning) when
    ``~correction`` is not set.
~tf_timeout : float, 0.2
    Seconds to wait for the transform at a message's stamp before that frame is dropped.
    After a failed lookup the next frames do not wait (so none is lost behind a blocked
    callback) until a lookup succeeds again.
~reset_jump : float, 1.0
    A stamp jump backwards larger than this (s) is a restart (bag looped): say so, go on.
~plausible_range : float, 20.0
    A detection farther from the camera (m) is ``implausible``: refused, counted.
~max_markers_per_frame : int, 100
    Markers of accepted ids corrected per MarkerArray at most; the rest are cut and counted
    (``markers_cut``), so that a huge array costs a bounded time.
~markers_rate_min, ~max_clock_lead, ~max_stamp_delay : float, 0.0, 5.0, 2.0
    Input monitoring (``input_monitor``): the rate below which /diagnostics warns (Hz, 0 =
    off), the lead (s) of a stamp over the wall clock beyond which a frame is refused,
    the delay (s) behind the clock beyond which /diagnostics reports the stamps.

Subscribers
-----------
/ar_detector/ar_markers (visualization_msgs/MarkerArray)
    One marker per detection: id, header (image stamp), pose.position in the camera frame.

Publishers
----------
/diagnostics (diagnostic_msgs/DiagnosticArray), 1 Hz
    Its counters: accepted, rejected by reason, dropped by reason;
    WARN while something is being dropped. The input (``input_monitor``): ERROR while every
    frame is refused, WARN on refusals; its rate and stamp delay. Latency
    (``latency_monitor``): p50 / p99 / max of a frame's stamp to its /correctedPosition over
    the last ``~latency_window`` (int, 500) frames.
/correctedPosition (ar_markers_correction/PointArray)
    Accepted markers in ``~target_frame``: corrected position and per-axis standard
    deviation (the covariance diag(σ²) rotated by the mount rotation, see
    ``corrector.rotate_deviation``). Published for every non-empty input frame (empty when
    nothing was accepted), as in the thesis. The points' ``header.seq`` numbers the non-empty
    frames published (1, 2, ...), so that the EKF sees the frames lost on the way.
"""

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import Point, PointStamped
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from ar_markers_correction.msg import BetterPoints, PointArray

from ar_markers_correction.core.calibration_model import CalibrationModel
from ar_markers_correction.core.corrector import (MarkerCorrector, REJECTION_REASONS,
                                                  transform_markers)
from ar_markers_correction.nodes import params
from ar_markers_correction.nodes.input_monitor import InputMonitor
from ar_markers_correction.nodes.latency_monitor import LatencyMonitor
from ar_markers_correction.nodes.ros_util import Diagnostics, DropCounter, get_params
from ar_markers_correction.core.transforms import quaternion_to_matrix

OPTIONS = params.CORRECTOR
DEFAULTS = OPTIONS.defaults()

#: The latency stage on /diagnostics: a MarkerArray's (image) stamp to its /correctedPosition.
LATENCY_STAGE = 'detection stamp to correctedPosition'

REASON_TEXT = {
    'unknown_id': 'marker id not in ~accepted_ids',
    'non_finite': 'marker position is NaN or infinite',
    'behind_camera': 'marker behind the camera (z <= 0)',
    'out_of_range': 'marker farther than ~max_range',
    'implausible': 'marker farther from the camera than ~plausible_range',
}


def load_model(cfg):
    """The calibration model the parameters ask for."""
    model = (CalibrationModel.from_yaml(cfg['calibration_file']) if cfg['calibration_file']
             else CalibrationModel.thesis_default())
    if not cfg['correction']:
        model = CalibrationModel.identity(model.polyX_dev, model.polyZ_dev, model.sigma_y,
                                          model.sigma_floor)
    return model


class CorrectorNode(object):
    """All ROS contact of the corrector; the maths is in :class:`MarkerCorrector`."""

    def __init__(self):
        self.cfg = get_params(DEFAULTS)
        if rospy.has_param('~correction_enabled'):
            used = not rospy.has_param('~correction')
            rospy.logwarn('ar_marker_corrector: ~correction_enabled is deprecated (%s), use '
                          '~correction', 'used' if used else 'ignored: ~correction is set')
            if used:
                self.cfg['correction'] = bool(rospy.get_param('~correction_enabled'))
        self.model = load_model(self.cfg)
        self.corrector = MarkerCorrector(self.model, self.cfg['accepted_ids'],
                                         float(self.cfg['max_range']),
                                         float(self.cfg['plausible_range']))
        self.drops = DropCounter('ar_marker_corrector')
        self.reported = dict(self.corrector.rejected)
        self.last_stamp = None
        self.published = 0
        self.published_points = 0     # non-empty frames published: the points' header.seq
        self.tf_ok = True
        self.tf_buffer = tf2_ros.Buffer(rospy.Duration(120.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.pub = rospy.Publisher('/correctedPosition', PointArray, queue_size=10)
        self.diagnostics = Diagnostics('ar_marker_corrector', lambda: dict(
            [('frames published', self.published), ('markers accepted', self.corrector.accepted)]
            + [('rejected ' + k, n) for k, n in sorted(self.corrector.rejected.items())]),
            self.drops)
        self.monitor = InputMonitor([('/ar_detector/ar_markers', self.cfg['markers_rate_min'])],
                                    self.cfg['max_clock_lead'], self.cfg['max_stamp_delay'])
        self.latency = LatencyMonitor((LATENCY_STAGE,), self.cfg['latency_window'],
                                      self.monitor.updater)
        self.sub = rospy.Subscriber('/ar_detector/ar_markers', MarkerArray, self.on_markers,
                                    queue_size=100)
        rospy.loginfo('ar_marker_corrector: ids %s, range <= %.2f m, %s -> %s, correction %s (%s)',
                      sorted(self.corrector.accepted_ids), self.corrector.max_range_z,
                      self.cfg['camera_frame'], self.cfg['target_frame'],
                      'on' if self.cfg['correction'] else 'OFF',
                      self.cfg['calibration_file'] or 'thesis defaults')

    def source_frame(self, marker):
        frame = marker.header.frame_id.lstrip('/')
        return frame if (self.cfg['use_message_frame'] and frame) else self.cfg['camera_frame']

    def lookup(self, source, stamp):
        """(R, t) of source → target at ``stamp``, or None (counted) when tf cannot give it."""
        # Wait up to tf_timeout while tf works; once a lookup failed, do not wait again until
        # one succeeds: frames queued behind a blocked callback would be lost uncounted.
        timeout = self.cfg['tf_timeout'] if self.tf_ok else 0.0
        try:
            tf = self.tf_buffer.lookup_transform(self.cfg['target_frame'], source, stamp,
                                                 rospy.Duration(timeout))
        except (tf2_ros.LookupException, tf2_ros.ConnectivityException,
                tf2_ros.ExtrapolationException, tf2_ros.TransformException) as err:
            self.tf_ok = False
            why = str(err).splitlines()[0] if str(err) else type(err).__name__
            self.drops.count('no_transform', 'no transform %s -> %s at %.3f s yet, frame dropped'
                             ' (%s)' % (source, self.cfg['target_frame'], stamp.to_sec(), why))
            return None
        self.tf_ok = True
        r = tf.transform.rotation
        t = tf.transform.translation
        return quaternion_to_matrix((r.x, r.y, r.z, r.w)), np.array([t.x, t.y, t.z])

    def on_markers(self, msg):
        if not msg.markers:
            self.drops.count('empty', 'empty MarkerArray, nothing to correct', 'info')
            return
        stamp = msg.markers[0].header.stamp
        t = stamp.to_sec()
        if self.monitor.receive('/ar_detector/ar_markers', msg, stamp):
            self.drops.count('future_of_clock', 'MarkerArray at %.3f s is ahead of the clock by '
                             'more than ~max_clock_lead: dropped' % t)
            return
        if self.last_stamp is not None and t < self.last_stamp:
            if self.last_stamp - t > self.cfg['reset_jump']:
                rospy.logwarn('ar_marker_corrector: stamps jumped back %.1f s (bag restarted?): '
                              'starting over', self.last_stamp - t)
            else:
                self.drops.count('stale', 'MarkerArray at %.3f s is older than one already '
                                 'processed (%.3f s): dropped' % (t, self.last_stamp))
                self.monitor.refuse('/ar_detector/ar_markers', 'stale')
                return
        self.last_stamp = t
        self._correct(msg)

    def _correct(self, msg):
        """Correct, move and publish the markers of one frame (at most
        ``~max_markers_per_frame`` of the accepted ids)."""
        out = PointArray()
        transforms = {}
        lost_tf = False
        keep, cut = self.corrector.select([m.id for m in msg.markers],
                                          self.cfg['max_markers_per_frame'])
        if cut:
            self.drops.count('markers_cut', '%d markers beyond ~max_markers_per_frame cut from '
                             'a frame' % cut)
            self.drops.counts['markers_cut'] += cut - 1
        accepted, keys = [], []
        for m in (msg.markers[k] for k in keep):
            p = m.pose.position
            corrected = self.corrector.process([(m.id, p.x, p.y, p.z)])
            if not corrected:
                continue
            key = (self.source_frame(m), m.header.stamp)
            if key not in transforms:
                transforms[key] = self.lookup(*key)
            if transforms[key] is None:
                lost_tf = True
                continue
            accepted.append(corrected[0])
            keys.append(key)
        moved = list(accepted)
        for key in set(keys):        # one transform per (frame, stamp), the input order kept
            idx = [i for i, k in enumerate(keys) if k == key]
            for i, mk in zip(idx, transform_markers([accepted[i] for i in idx], *transforms[key])):
                moved[i] = mk
        # one Header per stamp, shared by the frame's points (serialized by value), numbered
        # with the frame in header.seq
        seq, headers = self.published_points + 1, {}
        for stamp in set(key[1] for key in keys):
            headers[stamp] = Header(seq=seq, stamp=stamp, frame_id=self.cfg['target_frame'])
        out.points = [self._to_msg(mk, headers[key[1]]) for mk, key in zip(moved, keys)]
        self._report_rejections()
        if lost_tf and not out.points:
            self.monitor.refuse('/ar_detector/ar_markers', 'no_transform')
            return   # the frame waited for tf in vain: counted, nothing to publish
        if out.points:
            self.published_points = seq
        self.pub.publish(out)
        self.latency.since(LATENCY_STAGE, msg.markers[0].header.stamp)
        self.published += 1
        self.monitor.use('/ar_detector/ar_markers')

    @staticmethod
    def _to_msg(marker, header):
        """BetterPoints of a moved marker, both points stamped by ``header``."""
        px, py, pz = marker.position.tolist()
        dx, dy, dz = marker.deviation.tolist()
        return BetterPoints(id=int(marker.id),
                            position=PointStamped(header=header, point=Point(px, py, pz)),
                            deviation=PointStamped(header=header, point=Point(dx, dy, dz)))

    def _report_rejections(self):
        for reason in REJECTION_REASONS:
            n = self.corrector.rejected[reason]
            if n > self.reported.get(reason, 0):
                self.drops.count(reason, REASON_TEXT[reason],
                                 'info' if reason in ('unknown_id', 'out_of_range') else 'warn')
                self.drops.counts[reason] = n
        self.reported = dict(self.corrector.rejected)

    def spin(self):
        rospy.spin()
        rospy.loginfo('ar_marker_corrector: published %d frames, accepted %d markers; '
                      'rejected %s; dropped %s', self.published, self.corrector.accepted,
                      self.corrector.rejected, self.drops.summary())


def main():
    rospy.init_node('ar_marker_corrector')
    try:
        node = CorrectorNode()
    except (ValueError, IOError, OSError) as err:
        rospy.logfatal('ar_marker_corrector: %s', err)
        raise SystemExit(1)
    node.spin()
