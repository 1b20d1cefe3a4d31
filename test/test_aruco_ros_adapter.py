"""Unit tests of the aruco_ros adapter's conversion (no roscore).

``detection_msgs.markers_from_aruco_ros`` turns aruco_ros' ``aruco_msgs/MarkerArray`` into our
interface. It is tested twice:

* duck-typed, with plain Python objects (runs anywhere, also without ROS);
* with real message classes: genpy generates ``aruco_msgs`` from the test-only copy of its
  definitions (``test/aruco_msgs_copy/msg``) into a temporary directory; a MarkerArray is
  serialised, deserialised and converted into a real visualization_msgs/MarkerArray (skipped
  where genpy or the ROS message definitions are missing, e.g. in the Python 3.8 venv).
"""
import io
import math
import os
import sys
from types import SimpleNamespace as NS

import pytest

from ar_markers_correction.nodes.detection_msgs import NAMESPACE, markers_from_aruco_ros

HERE = os.path.dirname(os.path.abspath(__file__))
COPY = os.path.join(HERE, 'aruco_msgs_copy', 'msg')


class FakeStamp(object):
    def __init__(self, secs, nsecs=0):
        self.secs, self.nsecs = secs, nsecs


def vec(**kw):
    return NS(**kw)


class FakeMarker(object):
    """Fields of visualization_msgs/Marker that the builder fills."""

    def __init__(self):
        self.header = NS(stamp=None, frame_id='')
        self.ns, self.id, self.type, self.action = '', 0, 0, 0
        self.pose = NS(position=vec(x=0.0, y=0.0, z=0.0),
                       orientation=vec(x=0.0, y=0.0, z=0.0, w=0.0))
        self.scale = vec(x=0.0, y=0.0, z=0.0)
        self.color = vec(r=0.0, g=0.0, b=0.0, a=0.0)


class FakeArray(object):
    def __init__(self):
        self.markers = []


def aruco_marker(mid, xyz, stamp, frame='camera_color_optical_frame', q=(0.0, 0.0, 0.0, 1.0)):
    return NS(header=NS(stamp=stamp, frame_id=frame), id=mid, confidence=0.9,
              pose=NS(pose=NS(position=vec(x=xyz[0], y=xyz[1], z=xyz[2]),
                              orientation=vec(x=q[0], y=q[1], z=q[2], w=q[3])),
                      covariance=[0.0] * 36))


def test_duck_typed_conversion():
    s1, s0 = FakeStamp(100, 5), FakeStamp(0, 0)
    arr = NS(header=NS(stamp=FakeStamp(99, 7), frame_id='cam_array'), markers=[
        aruco_marker(20, (0.1, -0.05, 2.0), s1),
        aruco_marker(22, (-0.3, -0.04, 1.2), s0, frame='', q=(0.0, 0.7071, 0.0, 0.7071)),
        aruco_marker(23, (float('nan'), 0.0, 1.0), s1),
        aruco_marker(24, (0.0, 0.0, 1.0), s1, q=(0.0, 0.0, 0.0, 0.0)),
    ])
    out = markers_from_aruco_ros(arr, classes=(FakeMarker, FakeArray))
    assert [m.id for m in out.markers] == [20, 22, 24]          # the NaN one left out
    m20, m22, m24 = out.markers
    assert (m20.pose.position.x, m20.pose.position.y, m20.pose.position.z) == (0.1, -0.05, 2.0)
    assert m20.header.stamp is s1 and m20.header.frame_id == 'camera_color_optical_frame'
    # a zero stamp takes the array's header
    assert m22.header.stamp.secs == 99 and m22.header.frame_id == 'cam_array'
    assert m22.pose.orientation.y == pytest.approx(0.7071)
    # a zero quaternion becomes the identity
    assert (m24.pose.orientation.x, m24.pose.orientation.w) == (0.0, 1.0)
    assert m20.ns == NAMESPACE and m20.type == 1 and m20.scale.x == 0.15
    # frame override
    out = markers_from_aruco_ros(arr, frame_id='camera_aruco', classes=(FakeMarker, FakeArray))
    assert {m.header.frame_id for m in out.markers} == {'camera_aruco'}
    # empty input, empty output
    empty = markers_from_aruco_ros(NS(header=None, markers=[]), classes=(FakeMarker, FakeArray))
    assert empty.markers == []


def _ros_msg_dirs():
    try:
        import rospkg
        rp = rospkg.RosPack()
        return dict((p, os.path.join(rp.get_path(p), 'msg')) for p in ('std_msgs', 'geometry_msgs'))
    except Exception:
        return None


@pytest.fixture(scope='module')
def aruco_msgs(tmp_path_factory):
    genpy_generator = pytest.importorskip('genpy.generator')
    generate_initpy = pytest.importorskip('genpy.generate_initpy')
    pytest.importorskip('visualization_msgs.msg')
    dirs = _ros_msg_dirs()
    if not dirs or not all(os.path.isdir(d) for d in dirs.values()):
        pytest.skip('std_msgs / geometry_msgs message definitions not found')
    root = tmp_path_factory.mktemp('gen')
    out = root / 'aruco_msgs' / 'msg'
    search = {'aruco_msgs': [COPY], 'std_msgs': [dirs['std_msgs']],
              'geometry_msgs': [dirs['geometry_msgs']]}
    files = [os.path.join(COPY, f) for f in ('Marker.msg', 'MarkerArray.msg')]
    rc = genpy_generator.MsgGenerator().generate_messages('aruco_msgs', files, str(out), search)
    assert rc == 0
    generate_initpy.write_modules(str(out))
    (root / 'aruco_msgs' / '__init__.py').write_text(u'')
    sys.path.insert(0, str(root))
    try:
        import importlib
        mod = importlib.import_module('aruco_msgs.msg')
        yield mod
    finally:
        sys.path.remove(str(root))
        for name in [n for n in sys.modules if n == 'aruco_msgs' or n.startswith('aruco_msgs.')]:
            del sys.modules[name]


def test_generated_classes_serialize_and_convert(aruco_msgs):
    import rospy  # noqa: F401  (genpy Time)
    from genpy import Time
    from visualization_msgs.msg import Marker, MarkerArray

    assert aruco_msgs.Marker._type == 'aruco_msgs/Marker'
    assert [s for s in aruco_msgs.Marker.__slots__] == ['header', 'id', 'pose', 'confidence']
    arr = aruco_msgs.MarkerArray()
    arr.header.stamp = Time(1600000010, 500)
    arr.header.frame_id = 'camera_color_optical_frame'
    for mid, xyz in ((20, (0.1, -0.05, 2.0)), (21, (-0.4, -0.05, 3.1))):
        m = aruco_msgs.Marker()
        m.header = arr.header
        m.id = mid
        m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = xyz
        m.pose.pose.orientation.w = 1.0
        m.confidence = 0.8
        arr.markers.append(m)
    buf = io.BytesIO()
    arr.serialize(buf)
    back = aruco_msgs.MarkerArray()
    back.deserialize(buf.getvalue())
    assert [m.id for m in back.markers] == [20, 21]
    assert back.markers[1].pose.pose.position.z == pytest.approx(3.1)

    out = markers_from_aruco_ros(back)
    assert isinstance(out, MarkerArray) and all(isinstance(m, Marker) for m in out.markers)
    assert [m.id for m in out.markers] == [20, 21]
    assert out.markers[0].header.stamp == Time(1600000010, 500)
    assert out.markers[0].header.frame_id == 'camera_color_optical_frame'
    assert out.markers[1].pose.position.x == pytest.approx(-0.4)
    assert math.isclose(out.markers[1].pose.orientation.w, 1.0)
    buf = io.BytesIO()
    out.serialize(buf)                    # a valid message
    assert len(buf.getvalue()) > 0
