#!/usr/bin/env python3
"""rostest checker of the OpenCV ArUco detector node (aruco_detector.py, node ``ar_detector``).

Started by ``test/detector_node.test`` with the image on ``/test_cam/image_raw`` and
camera_info on ``/test_cam/camera_info``. Checks, in order:

* lazy subscription: with nobody on ``/ar_detector/ar_markers`` or ``~debug_image`` the node
  is not subscribed to the image; it subscribes when the checker subscribes to the markers,
  and unsubscribes (within the 1 s poll) when the checker leaves;
* an image before any camera_info, an unsupported encoding (16UC1) and an image whose size
  is not camera_info's are dropped with an error on /rosout naming the problem, and the node
  goes on;
* a rendered 640x360 image (rgb8 and bgr8) with markers 20 and 23 gives one MarkerArray with
  those ids, the image's header, positions within 2 % of range of the truth;
* ``~debug_image`` is a bgr8 image of the same size while subscribed.
"""
import math
import sys
import threading
import time
import unittest

import numpy as np
import rosgraph
import rospy
import rostest
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import Image
from visualization_msgs.msg import MarkerArray

from ar_markers_correction.sim.camera_geometry import camera_position, optical_positions
from ar_markers_correction.sim.world import CameraModel, Marker
from ar_markers_correction.nodes.image_conversion import numpy_to_image
from ar_markers_correction.vision.render import MarkerRenderer, PinholeCamera
from ar_markers_correction.nodes.sim_node import camera_info_msg
from rostest_helpers import wait_for_publisher_connections, wait_for_subscriber_on_node, wait_until

NODE = '/ar_detector'
IMAGE, INFO, OUT, DEBUG = ('/test_cam/image_raw', '/test_cam/camera_info',
                           '/ar_detector/ar_markers', '/ar_detector/debug_image')
MOUNT = CameraModel()
POSE = np.zeros(3)
CAM = PinholeCamera.spec(0.5)


def place(marker_id, rng, bearing_deg):
    c = camera_position(POSE, MOUNT)
    b = math.radians(bearing_deg)
    p = c + np.array([rng * math.cos(b), rng * math.sin(b), 0.05])
    return Marker(marker_id, p[0], p[1], p[2], math.pi + b)


def node_subscribes_image():
    _, subs, _ = rosgraph.Master(rospy.get_caller_id()).getSystemState()
    return any(topic == IMAGE and NODE in nodes for topic, nodes in subs)


class TestDetectorNode(unittest.TestCase):

    def setUp(self):
        self.lock = threading.Lock()
        self.outputs = []
        self.debug = []
        self.errors = []
        self.log_sub = rospy.Subscriber('/rosout', Log, self.on_log, queue_size=100)
        self.img_pub = rospy.Publisher(IMAGE, Image, queue_size=5)
        self.info_pub = rospy.Publisher(INFO, type(camera_info_msg(CAM, Image().header)),
                                        queue_size=5, latch=True)
        self.markers = [place(20, 1.5, -10), place(23, 2.2, 12)]
        self.image = MarkerRenderer(self.markers, mount=MOUNT, camera=CAM).render(POSE, 'bgr8')

    def on_log(self, msg):
        if msg.name == NODE and msg.level >= Log.ERROR:
            with self.lock:
                self.errors.append(msg.msg)

    def on_out(self, msg):
        with self.lock:
            self.outputs.append(msg)

    def on_debug(self, msg):
        with self.lock:
            self.debug.append(msg)

    def send(self, img, encoding, stamp, width=None):
        msg = numpy_to_image(img, encoding, msg_cls=Image)
        msg.header.stamp = rospy.Time.from_sec(stamp)
        msg.header.frame_id = 'camera_color_optical_frame'
        self.img_pub.publish(msg)
        return msg

    def wait_output(self, n, timeout=10.0):
        wait_until(lambda: len(self.outputs) >= n, timeout, '%d outputs on %s' % (n, OUT))

    def wait_error(self, text, timeout=10.0):
        wait_until(lambda: any(text in e for e in self.errors), timeout,
                   'an error containing %r on /rosout' % text)

    def test_detector_node(self):
        # -- lazy: not subscribed while nobody listens
        time.sleep(1.5)
        self.assertFalse(node_subscribes_image(), 'subscribed to the image with no listener')
        out_sub = rospy.Subscriber(OUT, MarkerArray, self.on_out, queue_size=20)
        wait_until(node_subscribes_image, 10.0, 'the node to subscribe to %s' % IMAGE)
        wait_for_subscriber_on_node(NODE, OUT)
        wait_for_publisher_connections(self.img_pub)

        # -- no camera_info yet: dropped, said so
        self.send(self.image, 'bgr8', 100.0)
        self.wait_error('no camera_info')
        self.info_pub.publish(camera_info_msg(CAM, Image().header))
        time.sleep(0.5)

        # -- bad encoding, wrong size: dropped, said so
        bad = numpy_to_image(np.zeros((CAM.height, CAM.width * 2), np.uint8), 'mono8',
                             msg_cls=Image)
        bad.encoding, bad.width = '16UC1', CAM.width
        self.img_pub.publish(bad)
        self.wait_error('16UC1')
        self.send(self.image[::2, ::2].copy(), 'bgr8', 102.0)
        self.wait_error('camera_info says')
        with self.lock:
            self.assertEqual(self.outputs, [], 'a bad image gave an output')

        # -- good images, rgb8 then bgr8
        sent = self.send(self.image[:, :, ::-1].copy(), 'rgb8', 103.0)
        self.wait_output(1)
        self.send(self.image, 'bgr8', 104.0)
        self.wait_output(2)
        truth = dict((m.id, optical_positions(POSE, MOUNT, m.position[None])[0])
                     for m in self.markers)
        with self.lock:
            outs = list(self.outputs)
        for out, stamp in zip(outs, (103.0, 104.0)):
            self.assertEqual(sorted(m.id for m in out.markers), [20, 23])
            for m in out.markers:
                self.assertAlmostEqual(m.header.stamp.to_sec(), stamp, places=6)
                self.assertEqual(m.header.frame_id, sent.header.frame_id)
                p = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
                err = np.linalg.norm(p - truth[m.id]) / np.linalg.norm(truth[m.id])
                self.assertLess(err, 0.02, 'marker %d: %.1f %% of range' % (m.id, 100 * err))
                q = m.pose.orientation
                self.assertAlmostEqual(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, places=6)

        # -- the debug image while subscribed
        dbg_sub = rospy.Subscriber(DEBUG, Image, self.on_debug, queue_size=5)
        wait_for_subscriber_on_node(NODE, DEBUG)
        self.send(self.image, 'bgr8', 105.0)
        wait_until(lambda: len(self.debug) >= 1, 10.0, 'a debug image')
        d = self.debug[0]
        self.assertEqual((d.width, d.height, d.encoding), (CAM.width, CAM.height, 'bgr8'))
        self.assertAlmostEqual(d.header.stamp.to_sec(), 105.0, places=6)

        # -- everybody leaves: the node unsubscribes
        out_sub.unregister()
        dbg_sub.unregister()
        wait_until(lambda: not node_subscribes_image(), 10.0,
                   'the node to unsubscribe from %s' % IMAGE)


if __name__ == '__main__':
    rospy.init_node('check_detector_node')
    rostest.rosrun('ar_markers_correction', 'check_detector_node', TestDetectorNode, sys.argv)
