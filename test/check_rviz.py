#!/usr/bin/env python3
"""rostest checker of rviz/ekf_slam.rviz (test/rviz.test): does rviz really draw the landmarks?

rviz (started by launch/rviz.launch under a virtual X display) is looked at from outside:
``import -window root`` screenshots of the X screen are searched for pixels of the landmark
colour of ``messages.landmark_markers`` (magenta, 1.0 0.1 0.8).

1. Before anything is published: the 3-D view must be on the screen (its background colour
   fills a large rectangle) and hold no landmark-coloured pixels.
2. After the thesis' CIRS landmarks are published on /turtlebotEKF/landmarks (frame map),
   landmark-coloured pixels must appear, at each landmark's place in the top-down view
   (computed from the view's centre and scale in the .rviz file), and nowhere else.
3. Then the rest of the thesis' view is published (ground truth /odom, noisy odometry
   /odomNoise, EKF pose and path, corrected detections on /correctedPosition, turned into
   markers by corrected_markers_viz): the detections' colour must show up near the robot.
   That screenshot is the test's artefact: ``~output_dir``/rviz_screenshot.png.

Parameters: ~output_dir (str, required), ~rviz_config (str, the .rviz file, for the view),
~timeout (float, 60 s, per wait), ~min_pixels (int, 50).
"""
import math
import os
import subprocess
import sys
import time
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
import yaml
from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import Odometry, Path
from visualization_msgs.msg import Marker, MarkerArray

from ar_markers_correction.nodes.messages import LANDMARK_COLOR, landmark_markers
from ar_markers_correction.msg import BetterPoints, PointArray
from ar_markers_correction.core.transforms import yaw_to_quaternion

PKG = 'ar_markers_correction'
# the thesis' real arena at CIRS (SPEC.md): ArUco id -> (x, y) in metres
CIRS_LANDMARKS = {20: (0.13, 0.0), 17: (1.23, 0.60), 19: (2.76, 0.76), 18: (1.04, 1.87),
                  21: (0.0, 2.68), 22: (2.45, 2.73)}
BACKGROUND_MIN_PIXELS = 200000      # the 3-D view is ~1000 x 900 px of background colour
DETECTION_RGB = (255, 217, 0)       # corrected_viz_node's default sphere colour (1, 0.85, 0)
# (LANDMARK_RGB, the landmarks' magenta, is defined from ekf_node.LANDMARK_COLOR below)


# -- pixels --------------------------------------------------------------------------------
def screenshot(path):
    """Screenshot of the whole X screen into ``path`` (PNG); returns it as an RGB uint8 array."""
    subprocess.check_call(['import', '-window', 'root', path], timeout=30)
    ppm = subprocess.check_output(['convert', path, '-depth', '8', 'ppm:-'], timeout=30)
    return read_ppm(ppm)


def read_ppm(data):
    """RGB array (h, w, 3) of a binary PPM (P6, maxval 255)."""
    fields, pos = [], 0
    while len(fields) < 4:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b'#':
            pos = data.index(b'\n', pos) + 1
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        fields.append(data[pos:end])
        pos = end
    if fields[0] != b'P6' or int(fields[3]) != 255:
        raise ValueError('not an 8-bit P6 PPM')
    w, h = int(fields[1]), int(fields[2])
    return np.frombuffer(data[pos + 1:pos + 1 + w * h * 3], np.uint8).reshape(h, w, 3)


def colour_mask(img, rgb):
    """Pixels of the hue of ``rgb`` (a saturated colour), whatever the shading: each channel
    of the pixel, divided by its brightest channel, within 0.15 of the colour's, and bright
    enough (brightest channel >= 90)."""
    img = img.astype(float)
    peak = img.max(axis=2)
    ref = np.asarray(rgb, float) / max(rgb)
    norm = img / np.maximum(peak, 1.0)[..., None]
    return (peak >= 90) & (np.abs(norm - ref[None, None, :]).max(axis=2) <= 0.15)


LANDMARK_RGB = [255 * c for c in LANDMARK_COLOR[:3]]


def longest_run(flags, max_gap=12):
    """(first, last) of the longest run of True in a 1-D boolean array, bridging gaps of at
    most ``max_gap`` False (the grid lines across the view); None when all False."""
    idx = np.flatnonzero(flags)
    if len(idx) == 0:
        return None
    breaks = np.flatnonzero(np.diff(idx) > max_gap + 1)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [len(idx) - 1]])
    k = int(np.argmax(idx[ends] - idx[starts]))
    return int(idx[starts[k]]), int(idx[ends[k]])


def view_rectangle(img, background):
    """(x0, y0, x1, y1, n): the 3-D view, the block of rows and columns mostly (> 50 %) of
    exactly the background colour, and the number n of background pixels in it; or None."""
    bg = np.all(img == np.asarray(background, np.uint8)[None, None, :], axis=2)
    cols = longest_run(bg.mean(axis=0) > 0.5)           # the view is most of the height
    if cols is None:
        return None
    rows = longest_run(bg[:, cols[0]:cols[1] + 1].mean(axis=1) > 0.5)
    if rows is None:
        return None
    cols2 = longest_run(bg[rows[0]:rows[1] + 1, :].mean(axis=0) > 0.5)
    if cols2 is None:
        return None
    (x0, x1), (y0, y1) = cols2, rows
    return x0, y0, x1, y1, int(bg[y0:y1 + 1, x0:x1 + 1].sum())


class TopDownView(object):
    """Map coordinates -> screen pixels of rviz's TopDownOrtho view (Angle 0: +x right, +y up)."""

    def __init__(self, rviz_file):
        with open(rviz_file) as f:
            cfg = yaml.safe_load(f)
        manager = cfg['Visualization Manager']
        view = manager['Views']['Current']
        if view['Class'] != 'rviz/TopDownOrtho' or abs(float(view.get('Angle', 0))) > 1e-6:
            raise ValueError('%s: the check needs a TopDownOrtho view with Angle 0' % rviz_file)
        self.scale = float(view['Scale'])
        self.x, self.y = float(view['X']), float(view['Y'])
        self.background = [int(v) for v in manager['Global Options']['Background Color'].split(';')]
        self.centre = None
        self.rect = None

    def locate(self, img):
        rect = view_rectangle(img, self.background)
        if rect is None or rect[4] < BACKGROUND_MIN_PIXELS:
            return None
        x0, y0, x1, y1, _ = rect
        self.rect = rect
        # rviz's ortho camera looks at the middle of its render widget
        self.centre = ((x0 + x1 + 1) / 2.0, (y0 + y1 + 1) / 2.0)
        return rect

    def only_view(self, mask):
        """``mask`` with everything outside the 3-D view cleared (the panels have coloured
        icons and text, e.g. a yellow "Warn")."""
        out = np.zeros_like(mask)
        x0, y0, x1, y1, _ = self.rect
        out[y0:y1 + 1, x0:x1 + 1] = mask[y0:y1 + 1, x0:x1 + 1]
        return out

    def mask(self, img, rgb):
        """Pixels of the colour ``rgb`` (see colour_mask) inside the 3-D view."""
        return self.only_view(colour_mask(img, rgb))

    def pixel(self, x, y):
        return (self.centre[0] + self.scale * (x - self.x),
                self.centre[1] - self.scale * (y - self.y))


def pixels_near(mask, u, v, radius):
    ys, xs = np.nonzero(mask)
    return int(np.sum((xs - u) ** 2 + (ys - v) ** 2 <= radius ** 2))


def erode(mask):
    """``mask`` eroded by a 3 x 3 square: keeps the inside of solid shapes, drops the
    one-pixel mixes where two other colours blend (e.g. green arrows over the orange path)."""
    out = mask.copy()
    out[0, :] = out[-1, :] = False
    out[:, 0] = out[:, -1] = False
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            out[1:-1, 1:-1] &= mask[1 + dy:mask.shape[0] - 1 + dy, 1 + dx:mask.shape[1] - 1 + dx]
    return out


def pixels_far(mask, places, radius):
    """Number of pixels of ``mask`` farther than ``radius`` from every (u, v) of ``places``."""
    ys, xs = np.nonzero(mask)
    dist = np.full(len(xs), np.inf)
    for u, v in places:
        dist = np.minimum(dist, np.hypot(xs - u, ys - v))
    return int(np.sum(dist > radius))


# -- the fake scene -------------------------------------------------------------------------
def landmark_array(stamp, landmarks):
    """/turtlebotEKF/landmarks as ekf_node publishes it: a DELETEALL, then per landmark the
    markers of messages.landmark_markers."""
    clear = Marker()
    clear.header.stamp, clear.header.frame_id = stamp, 'map'
    clear.action = Marker.DELETEALL
    arr = MarkerArray(markers=[clear])
    for i, (mid, (x, y)) in enumerate(sorted(landmarks.items())):
        s = 0.04 + 0.015 * i                    # a different ellipse for each landmark
        cov = np.array([[s * s, 0.3 * s * s], [0.3 * s * s, 0.6 * s * s]])
        arr.markers.extend(landmark_markers(stamp, 'map', mid, (x, y), cov))
    return arr


def robot_track(step=0.05):
    """Ground truth (x, y, yaw) of a clockwise lap of the arena, ending at (0.7, 1.2) facing
    +y (landmarks 18 and 21 in view), and the noisy odometry: the same lap, turned and
    stretched more and more about its start, as odometry drifts."""
    corners = [(0.7, 2.2), (2.2, 2.2), (2.2, 0.4), (0.7, 0.4), (0.7, 1.2)]
    truth = []
    for (x0, y0), (x1, y1) in zip(corners[:-1], corners[1:]):
        n = int(round(math.hypot(x1 - x0, y1 - y0) / step))
        yaw = math.atan2(y1 - y0, x1 - x0)
        truth.extend((x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n, yaw) for k in range(n))
    truth.append(corners[-1] + (truth[-1][2],))
    noisy = []
    for k, (x, y, yaw) in enumerate(truth):
        d = k / float(len(truth) - 1)
        th, g = -0.15 * d, 1.0 + 0.06 * d
        dx, dy = g * (x - corners[0][0]), g * (y - corners[0][1])
        noisy.append((corners[0][0] + math.cos(th) * dx - math.sin(th) * dy,
                      corners[0][1] + math.sin(th) * dx + math.cos(th) * dy, yaw + th))
    return truth, noisy


def odometry(stamp, frame, pose, cov_xy=0.0, cov_yaw=0.0):
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x, msg.pose.pose.position.y = pose[0], pose[1]
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = yaw_to_quaternion(pose[2])
    cov = [0.0] * 36
    cov[0], cov[1], cov[6], cov[7] = cov_xy, 0.4 * cov_xy, 0.4 * cov_xy, 0.5 * cov_xy
    cov[14] = cov[21] = cov[28] = 1e-9
    cov[35] = cov_yaw
    msg.pose.covariance = cov
    return msg


def static_tf(stamp, parent, child, x=0.0, y=0.0, yaw=0.0):
    t = TransformStamped()
    t.header.stamp = stamp
    t.header.frame_id, t.child_frame_id = parent, child
    t.transform.translation.x, t.transform.translation.y = x, y
    r = t.transform.rotation
    r.x, r.y, r.z, r.w = yaw_to_quaternion(yaw)
    return t


def detections(stamp, robot, landmarks, max_range=2.0, half_fov=0.55):
    """PointArray (base_link) of the landmarks within range in front of the robot."""
    out = PointArray()
    c, s = math.cos(robot[2]), math.sin(robot[2])
    for mid, (lx, ly) in sorted(landmarks.items()):
        dx, dy = lx - robot[0], ly - robot[1]
        bx, by = c * dx + s * dy, -s * dx + c * dy
        if bx <= 0.2 or math.hypot(bx, by) > max_range or abs(math.atan2(by, bx)) > half_fov:
            continue
        p = BetterPoints()
        p.id = mid
        for field, vec in ((p.position, (bx + 0.04, by - 0.03, 0.15)),
                           (p.deviation, (0.01, 0.01, 0.02))):
            field.header.stamp = stamp
            field.header.frame_id = 'base_link'
            field.point.x, field.point.y, field.point.z = vec
        out.points.append(p)
    return out


# -- the test -------------------------------------------------------------------------------
class RvizDrawsTheMap(unittest.TestCase):
    """The three steps run in order (unittest sorts the names) and share the screen state."""
    view = None

    @classmethod
    def setUpClass(cls):
        rospy.init_node('check_rviz')
        if not os.environ.get('DISPLAY'):
            raise RuntimeError('no DISPLAY: run this rostest under xvfb-run (see .ci/test_all)')
        # realpath: in the workspace test-results/ is a link, dangling after a clean
        cls.out = os.path.realpath(rospy.get_param('~output_dir'))
        cls.timeout = float(rospy.get_param('~timeout', 60.0))
        cls.min_pixels = int(rospy.get_param('~min_pixels', 50))
        cls.view = TopDownView(rospy.get_param('~rviz_config'))
        if not os.path.isdir(cls.out):
            os.makedirs(cls.out)
        cls.pub_landmarks = rospy.Publisher('/turtlebotEKF/landmarks', MarkerArray, queue_size=1,
                                            latch=True)
        cls.pub_pose = rospy.Publisher('/turtlebotEKF/pose', Odometry, queue_size=10, latch=True)
        cls.pub_path = rospy.Publisher('/turtlebotEKF/path', Path, queue_size=1, latch=True)
        cls.pub_odom = rospy.Publisher('/odom', Odometry, queue_size=100)
        cls.pub_noise = rospy.Publisher('/odomNoise', Odometry, queue_size=100)
        cls.pub_points = rospy.Publisher('/correctedPosition', PointArray, queue_size=10)
        cls.tf = tf2_ros.StaticTransformBroadcaster()

    def shot(self, name):
        path = os.path.join(self.out, name)
        return screenshot(path)

    def wait_for(self, what, condition, period=1.0):
        """Poll ``condition()`` (returns a value or None) until it holds or ~timeout passes."""
        deadline = time.time() + self.timeout
        while not rospy.is_shutdown():
            value = condition()
            if value is not None:
                return value
            if time.time() > deadline:
                self.fail('timed out (%.0f s) waiting for %s' % (self.timeout, what))
            time.sleep(period)
        self.fail('shut down while waiting for %s' % what)

    def test_1_empty_view_has_no_landmark_colour(self):
        # rviz subscribes to the landmarks once it has loaded the configuration
        self.wait_for('rviz to subscribe to /turtlebotEKF/landmarks',
                      lambda: True if self.pub_landmarks.get_num_connections() > 0 else None, 0.2)
        t0 = time.time()

        def view_drawn():
            img = self.shot('rviz_screenshot_empty.png')
            return img if self.view.locate(img) is not None else None
        self.wait_for('rviz to draw its 3-D view', view_drawn)
        time.sleep(2.0)                                  # a few more frames of nothing
        img = self.shot('rviz_screenshot_empty.png')
        rect = self.view.locate(img)
        self.assertIsNotNone(rect, '3-D view lost')
        n = int(self.view.mask(img, LANDMARK_RGB).sum())
        k = int(self.view.mask(img, DETECTION_RGB).sum())
        rospy.loginfo('check_rviz: 3-D view %s after %.1f s; without landmarks: %d landmark-'
                      'coloured pixels, %d detection-coloured', rect, time.time() - t0, n, k)
        self.assertLessEqual(n, 5, 'landmark colour on the screen before any landmark: %d px' % n)
        self.assertLessEqual(k, 5, 'detection colour on the screen before any detection: %d px' % k)

    def test_2_landmarks_drawn_in_place(self):
        stamp = rospy.Time.now()
        self.tf.sendTransform([static_tf(stamp, 'map', 'odom'),
                               static_tf(stamp, 'map', 'odom_noise')])
        self.pub_landmarks.publish(landmark_array(stamp, CIRS_LANDMARKS))
        t0 = time.time()

        def drawn():
            img = self.shot('rviz_screenshot_landmarks.png')
            return img if (self.view.locate(img) is not None and
                           self.view.mask(img, LANDMARK_RGB).sum() > self.min_pixels) else None
        self.wait_for('landmark-coloured pixels', drawn)
        time.sleep(1.0)
        img = self.shot('rviz_screenshot_landmarks.png')
        self.assertIsNotNone(self.view.locate(img), '3-D view not found')
        mask = self.view.mask(img, LANDMARK_RGB)
        total = int(mask.sum())
        near = {}
        for mid, (x, y) in CIRS_LANDMARKS.items():
            u, v = self.view.pixel(x, y)
            near[mid] = pixels_near(mask, u, v, 0.08 * self.view.scale)   # cylinder: 0.06 m radius
        # everything landmark-coloured lies within a landmark's ellipse (largest: ~0.3 m)
        places = [self.view.pixel(x, y) for x, y in CIRS_LANDMARKS.values()]
        stray = pixels_far(mask, places, 0.4 * self.view.scale)
        rospy.loginfo('check_rviz: landmarks drawn after %.1f s: %d landmark-coloured pixels, '
                      'per landmark (within 0.08 m of its place) %s, stray %d', time.time() - t0,
                      total, dict(sorted(near.items())), stray)
        self.assertGreater(total, self.min_pixels)
        # the top of a cylinder (0.12 m wide) seen from above: ~450 px at 200 px/m
        disk = math.pi * (0.06 * self.view.scale) ** 2
        for mid, n in near.items():
            self.assertGreaterEqual(n, 0.4 * disk, 'landmark %d not drawn at its place: %d px, '
                                    'expected ~%.0f (%s)' % (mid, n, disk, near))
        self.assertLessEqual(stray, 0.02 * total, '%d of %d landmark-coloured pixels far from '
                             'every landmark' % (stray, total))

    def test_3_full_view(self):
        truth, noisy = robot_track()
        robot = truth[-1]
        stamp = rospy.Time.now()
        self.tf.sendTransform([static_tf(stamp, 'map', 'odom'),
                               static_tf(stamp, 'map', 'odom_noise'),
                               static_tf(stamp, 'odom', 'base_link', *robot),
                               static_tf(stamp, 'base_link', 'camera_aruco', 0.1, 0.0, 0.0)])
        rospy.sleep(0.5)
        path = Path()
        path.header.stamp, path.header.frame_id = stamp, 'map'
        for k, (x, y, yaw) in enumerate(truth):
            stamp = rospy.Time.now()
            e = 0.025 * math.sin(0.3 * k)
            self.pub_odom.publish(odometry(stamp, 'odom', (x, y, yaw)))
            self.pub_noise.publish(odometry(stamp, 'odom_noise', noisy[k]))
            ps = PoseStamped()
            ps.header = path.header
            ps.pose = odometry(stamp, 'map', (x + e, y - e, yaw)).pose.pose
            path.poses.append(ps)
            rospy.sleep(0.02)
        self.pub_path.publish(path)
        self.pub_pose.publish(odometry(rospy.Time.now(), 'map', (robot[0] + 0.02, robot[1] - 0.02,
                                                                 robot[2]), 0.004, 0.02))
        seen = detections(rospy.Time.now(), robot, CIRS_LANDMARKS)
        self.assertTrue(seen.points, 'the fake robot sees no landmark: fix the scene')

        def drawn():
            self.pub_points.publish(detections(rospy.Time.now(), robot, CIRS_LANDMARKS))
            img = self.shot('rviz_screenshot.png')
            return img if (self.view.locate(img) is not None and
                           self.view.mask(img, DETECTION_RGB).sum() > 20) else None
        t0 = time.time()
        self.wait_for('the corrected detections (corrected_markers_viz) to be drawn', drawn)
        for _ in range(3):       # a steady stream, as the corrector gives, for the final picture
            self.pub_points.publish(detections(rospy.Time.now(), robot, CIRS_LANDMARKS))
            rospy.sleep(0.3)
        img = self.shot('rviz_screenshot.png')
        self.assertIsNotNone(self.view.locate(img), '3-D view not found')
        mask = self.view.mask(img, DETECTION_RGB)
        c, s = math.cos(robot[2]), math.sin(robot[2])
        at = {}                                    # each detection's pixel (base_link -> map)
        for p in seen.points:
            bx, by = p.position.point.x, p.position.point.y
            at[p.id] = self.view.pixel(robot[0] + c * bx - s * by, robot[1] + s * bx + c * by)
        near = dict((mid, pixels_near(mask, u, v, 0.06 * self.view.scale))
                    for mid, (u, v) in at.items())
        # neither colour anywhere else: no other display (odometry, path, pose, covariance,
        # TF) is drawn in it, so the legend's colours stay apart (solid areas only: where
        # lines of two other colours cross, a few blended pixels can match)
        det_stray = pixels_far(erode(mask), at.values(), 0.3 * self.view.scale)
        lm = self.view.mask(img, LANDMARK_RGB)
        lm_stray = pixels_far(erode(lm), [self.view.pixel(x, y) for x, y in
                                          CIRS_LANDMARKS.values()], 0.4 * self.view.scale)
        rospy.loginfo('check_rviz: detections drawn after %.1f s: %d detection-coloured pixels, '
                      'per detection (within 0.06 m) %s, stray %d; landmark-coloured %d, stray %d;'
                      ' screenshot %s', time.time() - t0, int(mask.sum()), near, det_stray,
                      int(lm.sum()), lm_stray, os.path.join(self.out, 'rviz_screenshot.png'))
        for mid, k in near.items():
            self.assertGreaterEqual(k, 15, 'detection %d not drawn at its place (%s)' % (mid, near))
        self.assertGreater(int(lm.sum()), self.min_pixels, 'landmarks gone')
        self.assertLessEqual(lm_stray, 0.02 * lm.sum(), 'landmark colour elsewhere: %d px'
                             % lm_stray)
        self.assertLessEqual(det_stray, 0.05 * mask.sum(), 'detection colour elsewhere: %d px'
                             % det_stray)


if __name__ == '__main__':
    rostest.rosrun(PKG, 'check_rviz', RvizDrawsTheMap, sys.argv)
