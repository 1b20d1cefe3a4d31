"""ROS wrapper of the OpenCV ArUco detector (node ``ar_detector``, executable aruco_detector.py).

The detection itself is :class:`aruco_detection.ArucoMarkerDetector` (ROS-free); this class
owns the topics, the parameters and the error counters.

ROS Parameters (defaults in ``config/detector.yaml``)
-----------------------------------------------------
~dictionary : str, 'DICT_ARUCO_ORIGINAL'
    ArUco dictionary (an OpenCV ``DICT_*`` name).
~marker_size : float, 0.15
    Side of the black marker square, m.
~frame_id : str, ''
    Frame of the published markers; '' = the image's ``header.frame_id``.
~corner_refinement : str, 'edges'
    ``edges`` (edge-fitted and re-decoded corners, see aruco_detection) or OpenCV's
    ``none`` / ``subpix`` / ``contour`` / ``apriltag``.
~min_marker_distance_rate : float, 0.01
    OpenCV's ``minMarkerDistanceRate`` (see aruco_api.detector_parameters).
~adaptive_thresh_windows : int[3], [13, 13, 10]
    OpenCV's ``adaptiveThreshWinSizeMin``, ``Max``, ``Step`` (px): one threshold window by
    default (bench/detector, docs/decisions.md); two (min, min + step) on an OpenCV that
    finds nothing with one (4.2; aruco_api.threshold_windows).
~min_marker_perimeter_rate : float, 0.03
    OpenCV's ``minMarkerPerimeterRate``.
~detection_width : int, 0
    Candidates are looked for in the image shrunk to at most this width (px), then refined
    in the full image; 0 = the full image.
~roi_tracking : bool, False
    Between full-image searches look only in windows around the last image's markers.
~roi_margin : float, 1.0
    Window size beyond a marker's bounding box, in units of its larger side.
~full_frame_every : int, 10
    With ``~roi_tracking``: the whole image at least every this many images, and at once
    whenever a tracked marker is not found in its window.
~lazy : bool, True
    Subscribe to the image only while someone subscribes to ``~ar_markers`` or
    ``~debug_image`` (checked on every (un)subscription and every ``~poll_period`` s).
~poll_period : float, 1.0
    Seconds between two checks of the subscriber counts (wall clock).
~error_period : float, 5.0
    Seconds between two error messages of the same kind.

Subscribers
-----------
image (sensor_msgs/Image), remapped to /camera/color/image_raw by the launch file
    bgr8, rgb8 or mono8 (8UC3 / 8UC1 taken as bgr8 / mono8).
camera_info (sensor_msgs/CameraInfo), remapped to /camera/color/camera_info
    K (and D, plumb_bob or rational_polynomial) of the image; width and height must match.

Publishers
----------
~ar_markers (visualization_msgs/MarkerArray), i.e. /ar_detector/ar_markers
    One marker per detected ArUco: id, header = image header (frame overridable),
    pose.position = centre in the optical frame (m), pose.orientation from the marker's
    rotation. Published for every processed image, empty when nothing was found.
~debug_image (sensor_msgs/Image, bgr8)
    The image with outlines, ids, axes and z; drawn only while subscribed.

/diagnostics (diagnostic_msgs/DiagnosticArray), 1 Hz
    The image input (``input_monitor``: received, used, refused by reason, images lost as
    sequence gaps, e.g. by the one-image queue while a detection runs; its stamp delay) and
    the latency (``latency_monitor``): p50 / p99 / max of an image's stamp to its MarkerArray
    over the last ``~latency_window`` (int, 500) images.

Bad input (unsupported encoding, image size not that of camera_info, no camera_info yet,
an uncalibrated camera_info) is dropped with a throttled error naming it and a counter per
reason; the node keeps running and prints the counters when it stops.
"""
import threading
import time

import numpy as np
import rospy
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import Marker, MarkerArray

from ar_markers_correction.vision.aruco_detection import ArucoMarkerDetector
from ar_markers_correction.vision.drawing import draw_detections
from ar_markers_correction.nodes.detection_msgs import markers_from_detections
from ar_markers_correction.nodes.image_conversion import (ImageConversionError,
                                                          image_to_detector_input, numpy_to_image)
from ar_markers_correction.nodes import params
from ar_markers_correction.nodes.input_monitor import InputMonitor
from ar_markers_correction.nodes.latency_monitor import LatencyMonitor
from ar_markers_correction.nodes.ros_util import get_params

OPTIONS = params.DETECTOR
DEFAULTS = OPTIONS.defaults()

DISTORTION_MODELS = ('plumb_bob', 'rational_polynomial', '')
#: The latency stage on /diagnostics: an image's stamp to its MarkerArray.
LATENCY_STAGE = 'image stamp to ar_markers'


class _Listener(rospy.SubscribeListener):
    """Calls ``node.update_subscription()`` when a peer (un)subscribes to an output."""

    def __init__(self, node):
        super(_Listener, self).__init__()
        self.node = node

    def peer_subscribe(self, topic_name, topic_publish, peer_publish):
        self.node.update_subscription(force_on=True)

    def peer_unsubscribe(self, topic_name, num_peers):
        self.node.update_subscription()


class ErrorCounter(object):
    """Counts dropped inputs per reason; ``logerr`` at most once per ``period`` per reason."""

    def __init__(self, name, period):
        self.name = name
        self.period = float(period)
        self.counts = {}
        self._last = {}

    def drop(self, reason, text):
        n = self.counts.get(reason, 0) + 1
        self.counts[reason] = n
        now = time.time()
        last = self._last.get(reason)
        if last is None or now - last >= self.period:
            self._last[reason] = now
            rospy.logerr('%s: %s: image dropped (%s: %d so far)', self.name, text, reason, n)

    def summary(self):
        return ', '.join('%s=%d' % kv for kv in sorted(self.counts.items())) or 'nothing dropped'


class ArucoDetectorNode(object):
    """All ROS contact of the detector."""

    def __init__(self):
        self.cfg = get_params(DEFAULTS)
        self.name = rospy.get_name()
        self.detector = ArucoMarkerDetector(
            self.cfg['dictionary'], float(self.cfg['marker_size']),
            corner_refinement=self.cfg['corner_refinement'],
            min_marker_distance_rate=float(self.cfg['min_marker_distance_rate']),
            adaptive_thresh_windows=[int(v) for v in self.cfg['adaptive_thresh_windows']],
            min_marker_perimeter_rate=float(self.cfg['min_marker_perimeter_rate']),
            detection_width=int(self.cfg['detection_width']),
            roi_tracking=bool(self.cfg['roi_tracking']), roi_margin=float(self.cfg['roi_margin']),
            full_frame_every=int(self.cfg['full_frame_every']))
        self.errors = ErrorCounter(self.name, self.cfg['error_period'])
        self.lock = threading.Lock()
        self.info = None                  # (width, height, K, D) of the last good camera_info
        self.processed = 0
        self.detections = 0
        self.image_sub = None
        self._sub_lock = threading.Lock()
        self.monitor = InputMonitor([('image', 0.0)], self.cfg['max_clock_lead'],
                                    self.cfg['max_stamp_delay'])
        self.latency = LatencyMonitor((LATENCY_STAGE,), self.cfg['latency_window'],
                                      self.monitor.updater)
        listener = _Listener(self)
        self.pub = rospy.Publisher('~ar_markers', MarkerArray, queue_size=10,
                                   subscriber_listener=listener)
        self.debug_pub = rospy.Publisher('~debug_image', Image, queue_size=2,
                                         subscriber_listener=listener)
        self.info_sub = rospy.Subscriber('camera_info', CameraInfo, self.on_camera_info,
                                         queue_size=1)
        self.update_subscription()
        self._poller = None
        if self.cfg['lazy']:
            self._poller = threading.Thread(target=self._poll, name='subscriber_poll')
            self._poller.daemon = True
            self._poller.start()
        rospy.loginfo('%s: %s, marker %.3f m, corners %s, %s subscription to %s',
                      self.name, self.cfg['dictionary'], self.detector.marker_size,
                      self.cfg['corner_refinement'], 'lazy' if self.cfg['lazy'] else 'permanent',
                      rospy.resolve_name('image'))

    # -- lazy subscription -------------------------------------------------------------

    def wanted(self):
        """True when the image must be processed: not lazy, or an output has a subscriber."""
        return (not self.cfg['lazy'] or self.pub.get_num_connections() > 0
                or self.debug_pub.get_num_connections() > 0)

    def update_subscription(self, force_on=False):
        """Subscribe to / unsubscribe from the image as :meth:`wanted` says."""
        with self._sub_lock:
            want = force_on or self.wanted()
            if want and self.image_sub is None:
                self.image_sub = rospy.Subscriber('image', Image, self.on_image, queue_size=1,
                                                  buff_size=2 ** 24)
                self.monitor.resubscribed('image')
                rospy.loginfo('%s: subscribed to %s', self.name, self.image_sub.resolved_name)
            elif not want and self.image_sub is not None:
                rospy.loginfo('%s: nobody listens: unsubscribed from %s', self.name,
                              self.image_sub.resolved_name)
                self.image_sub.unregister()
                self.image_sub = None

    def _poll(self):
        while not rospy.is_shutdown():
            time.sleep(float(self.cfg['poll_period']))
            try:
                self.update_subscription()
            except Exception as err:   # a shutdown race: the topic is gone
                if not rospy.is_shutdown():
                    rospy.logwarn('%s: subscription check failed: %s', self.name, err)

    # -- callbacks ---------------------------------------------------------------------

    def on_camera_info(self, msg):
        K = np.array(msg.K, dtype=float).reshape(3, 3)
        if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0):
            self.errors.drop('bad_camera_info', 'camera_info K = %s is not a calibration '
                             '(zero or non-finite focal length)' % (list(msg.K),))
            return
        if msg.distortion_model not in DISTORTION_MODELS:
            self.errors.drop('bad_camera_info', 'camera_info distortion model %r is not '
                             'supported (expected %s)'
                             % (msg.distortion_model, ', '.join(DISTORTION_MODELS[:2])))
            return
        D = np.array(msg.D, dtype=float)
        with self.lock:
            self.info = (int(msg.width), int(msg.height), K, D)

    def _drop(self, reason, text):
        """The image is dropped: counted (log, /diagnostics)."""
        self.errors.drop(reason, text)
        self.monitor.refuse('image', reason)

    def on_image(self, msg):
        if self.monitor.receive('image', msg, msg.header.stamp, msg.header.seq):
            self.errors.drop('future_of_clock', 'image stamped more than ~max_clock_lead ahead '
                             'of the clock')
            return
        with self.lock:
            info = self.info
        if info is None:
            self._drop('no_camera_info', 'no camera_info received yet on %s'
                       % rospy.resolve_name('camera_info'))
            return
        width, height, K, D = info
        if (width and msg.width != width) or (height and msg.height != height):
            self._drop('size_mismatch', 'image is %dx%d but camera_info says %dx%d'
                       % (msg.width, msg.height, width, height))
            return
        try:
            img = image_to_detector_input(msg)
        except ImageConversionError as err:
            self._drop('bad_image', str(err))
            return
        try:
            self.detector.set_camera(K, D)
            result = self.detector.detect(img)
        except Exception as err:   # an OpenCV error on a strange image: count it, go on
            self._drop('detector_error', 'detection failed (%s)' % (err,))
            return
        out = markers_from_detections(result, msg.header, self.detector.marker_size,
                                      self.cfg['frame_id'], classes=(Marker, MarkerArray))
        self.pub.publish(out)
        self.latency.since(LATENCY_STAGE, msg.header.stamp)
        self.monitor.use('image')
        self.processed += 1
        self.detections += len(out.markers)
        if self.debug_pub.get_num_connections() > 0:
            dbg = draw_detections(img, result, K, D, self.detector.marker_size)
            self.debug_pub.publish(numpy_to_image(dbg, 'bgr8', msg.header, Image))

    def spin(self):
        rospy.spin()
        rospy.loginfo('%s: processed %d images (%d searched whole, %d in ROI windows), '
                      'published %d detections; dropped: %s', self.name, self.processed,
                      self.detector.full_searches, self.detector.window_searches,
                      self.detections, self.errors.summary())


def main():
    rospy.init_node('ar_detector')
    try:
        node = ArucoDetectorNode()
    except (ValueError, RuntimeError) as err:
        rospy.logfatal('ar_detector: %s', err)
        raise SystemExit(1)
    node.spin()
