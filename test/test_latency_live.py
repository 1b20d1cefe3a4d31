"""Each node's latency status on /diagnostics, live: the nodes of the robot's chain (odomNoise,
the corrector, turtlebotEKF, our OpenCV detector) on a private roscore (own port, wall clock),
driven for a few seconds by this test: /odom at 50 Hz, rendered images at 5 Hz to the
detector (-> corrector -> EKF) and, from the test, detections at 10 Hz to the corrector.

Asserted (behaviour, not timings): every node publishes ``<node>: latency`` with the stages it
documents, measured on the wall clock; the count is the ``~latency_window`` given (the last N)
once more messages passed, the total counts every output; 0 <= p50 <= p99 <= max, finite;
the EKF's detection-to-pose total is at most its applied frames and its odometry-to-pose
total at most the odometry it used. The EKF's ``~landmarks`` display, built only while
subscribed, reaches a subscriber that comes after the run with every landmark of the map.

Skipped when ROS (roscore, the built package) is not available.
"""
import math
import sys
import threading
import time

import numpy as np
import pytest

from live_ros import in_child, private_ros, skip_without_ros

skip_without_ros('diagnostic_updater')

from ar_markers_correction.sim.camera_geometry import optical_positions  # noqa: E402
from ar_markers_correction.sim.world import CameraModel, Marker  # noqa: E402
from ar_markers_correction.tools import replay  # noqa: E402

WINDOW = 40
MOUNT = ['0.10', '0', '0.20', '-1.5707963267948966', '0', '-1.5707963267948966', 'base_link',
         'camera_aruco']
#: status -> the stages it must report
STAGES = {'odomNoise: latency': ['odom stamp to odomNoise'],
          'ar_marker_corrector: latency': ['detection stamp to correctedPosition'],
          'turtlebotEKF: latency': ['detection stamp to pose', 'odometry stamp to pose'],
          'ar_detector: latency': ['image stamp to ar_markers']}
MARKERS = [Marker(k, 2.5 + 0.4 * (k % 2), 0.3 * (k // 2 - 1), 0.15 + 0.22 * (k % 2), math.pi)
           for k in range(6)]


@pytest.fixture
def system(tmp_path):
    """A private roscore with the nodes; stops everything."""
    with private_ros(tmp_path) as (env, start):
        w = '_latency_window:=%d' % WINDOW
        start('mount', ['rosrun', 'tf2_ros', 'static_transform_publisher'] + MOUNT)
        start('odomNoise', ['rosrun', 'ar_markers_correction', 'odomNoise.py', '_seed:=3', w])
        start('corrector', ['rosrun', 'ar_markers_correction', 'dataGetter.py',
                            '_correction:=false', '_accepted_ids:=[0,1,2,3,4,5]', w])
        start('ekf', ['rosrun', 'ar_markers_correction', 'turtlebotEKF.py', 'odom:=/odomNoise',
                      w])
        start('detector', ['rosrun', 'ar_markers_correction', 'aruco_detector.py',
                           '__name:=ar_detector', 'image:=/camera/image', '_lazy:=false',
                           'camera_info:=/camera/camera_info', w])
        assert replay._wait_for_nodes(env, ['/odomNoise', '/ar_marker_corrector',
                                            '/turtlebotEKF', '/ar_detector']), 'no nodes'
        yield


def drive(rospy, seconds):
    """/odom at 50 Hz (a robot turning on the spot slowly), images at 5 Hz and detections
    at 10 Hz, wall stamps; returns the number of odometry messages published."""
    from nav_msgs.msg import Odometry  # noqa: F401
    from sensor_msgs.msg import CameraInfo, Image
    from visualization_msgs.msg import MarkerArray
    from ar_markers_correction.nodes.image_conversion import numpy_to_image
    from ar_markers_correction.nodes.messages import detections_msg, truth_odometry_msg
    from ar_markers_correction.nodes.sim_node import camera_info_msg
    from ar_markers_correction.vision.render import MarkerRenderer, PinholeCamera
    renderer = MarkerRenderer(MARKERS, mount=CameraModel(), camera=PinholeCamera.spec(0.5))
    img = numpy_to_image(renderer.render([0.0, 0.0, 0.0], 'bgr8'), 'bgr8', msg_cls=Image)
    info = camera_info_msg(renderer.camera, img.header)
    pubs = {'odom': rospy.Publisher('/odom', Odometry, queue_size=50),
            'det': rospy.Publisher('/ar_detector/ar_markers', MarkerArray, queue_size=10),
            'img': rospy.Publisher('/camera/image', Image, queue_size=2),
            'info': rospy.Publisher('/camera/camera_info', CameraInfo, queue_size=2)}
    time.sleep(2.0)
    points = np.array([m.position for m in MARKERS])
    n, yaw, t0 = 0, 0.0, time.time()
    while time.time() - t0 < seconds:
        stamp = rospy.Time.now()
        yaw += 0.05 / 50.0
        odom = truth_odometry_msg(0.0, (0.0, 0.0, yaw), (0.0, 0.05))
        odom.header.stamp = stamp
        pubs['odom'].publish(odom)
        n += 1
        if n % 5 == 0:
            opt = optical_positions((0.0, 0.0, yaw), CameraModel(), points)
            arr = detections_msg(0.0, [(m.id,) + tuple(p) for m, p in zip(MARKERS, opt)],
                                 'camera_aruco')
            for m in arr.markers:
                m.header.stamp = stamp
            pubs['det'].publish(arr)
        if n % 10 == 0:
            img.header.stamp = info.header.stamp = stamp
            pubs['info'].publish(info)
            pubs['img'].publish(img)
        time.sleep(max(0.0, t0 + n / 50.0 - time.time()))
    return n


def collect(rospy, names, seconds):
    """The last values of the statuses ``names`` seen on /diagnostics within ``seconds``."""
    from diagnostic_msgs.msg import DiagnosticArray
    out, lock = {}, threading.Lock()

    def on(msg):
        with lock:
            for st in msg.status:
                if st.name in names:
                    out[st.name] = (st.level, st.message, dict((kv.key, kv.value)
                                                               for kv in st.values))
    sub = rospy.Subscriber('/diagnostics', DiagnosticArray, on, queue_size=100)
    time.sleep(seconds)
    sub.unregister()
    with lock:
        return dict(out)


def landmarks_on_subscribe(rospy, timeout=10.0):
    """The landmark ids of the first /turtlebotEKF/landmarks a new subscriber receives."""
    from visualization_msgs.msg import Marker, MarkerArray
    got = []
    sub = rospy.Subscriber('/turtlebotEKF/landmarks', MarkerArray, got.append, queue_size=5)
    t_end = time.time() + timeout
    while not got and time.time() < t_end:
        time.sleep(0.1)
    sub.unregister()
    return set(m.id for m in got[0].markers if m.action == Marker.ADD) if got else set()


def test_every_node_reports_its_latency_on_diagnostics(system):
    in_child(_every_node_reports_its_latency_on_diagnostics)


def _every_node_reports_its_latency_on_diagnostics():
    import rospy
    rospy.init_node('latency_test', anonymous=True, disable_signals=True)
    n_odom = drive(rospy, 5.0)
    names = set(STAGES) | {'turtlebotEKF: counters', 'turtlebotEKF: odom input'}
    snap = collect(rospy, names, 3.5)
    assert set(STAGES) <= set(snap), sorted(snap)
    for status, stages in STAGES.items():
        level, message, values = snap[status]
        assert level == 0 and stages[0] in message, (status, message)
        assert values['clock'] == 'wall' and values['window (messages)'] == str(WINDOW)
        for stage in stages:
            count, total = int(values[stage + ' count']), int(values[stage + ' total'])
            assert 1 <= count <= WINDOW and total >= count, (status, stage, values)
            p50, p99, mx = (float(values['%s %s (ms)' % (stage, k)])
                            for k in ('p50', 'p99', 'max'))
            assert 0.0 <= p50 <= p99 <= mx < 1e4, (status, stage, p50, p99, mx)
    odom = snap['odomNoise: latency'][2]
    assert int(odom['odom stamp to odomNoise count']) == WINDOW      # the last N only
    assert int(odom['odom stamp to odomNoise total']) <= n_odom
    ekf = snap['turtlebotEKF: latency'][2]
    counters = snap['turtlebotEKF: counters'][2]
    assert int(ekf['detection stamp to pose total']) <= int(counters['frames'])
    assert int(ekf['odometry stamp to pose total']) <= int(counters['odom']) <= n_odom
    # ~landmarks is built only while subscribed: a subscriber that comes now gets the map's
    marker_ids = landmarks_on_subscribe(rospy)
    assert marker_ids == set(range(int(counters['landmarks']))) and marker_ids, marker_ids
    print('latency statuses:', dict((k, v[1]) for k, v in snap.items()), file=sys.stderr)
