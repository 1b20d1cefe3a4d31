"""The detector interface ``/ar_detector/ar_markers`` (visualization_msgs/MarkerArray) built
from our detector's results or from aruco_ros' ``aruco_msgs/MarkerArray`` (ROS-free: the
message classes are passed in, or imported when first needed).

One ``Marker`` per detected ArUco (SPEC "Detector input"): ``id`` = ArUco id, ``header`` =
the image's (stamp and optical frame), ``pose.position`` = marker centre in the camera optical
frame (x right, y down, z forward, m), ``pose.orientation`` = the marker's rotation in that
frame; drawn in rviz as a flat green cube of the marker's size (namespace ``aruco``, as the
simulated bags, :func:`nodes.messages.detections_msg`).
"""
import math

__all__ = ['NAMESPACE', 'marker_array_classes', 'make_marker', 'markers_from_detections',
           'markers_from_aruco_ros']

NAMESPACE = 'aruco'


def marker_array_classes():
    """``(Marker, MarkerArray)`` of visualization_msgs (imported here, not at module load)."""
    from visualization_msgs.msg import Marker, MarkerArray
    return Marker, MarkerArray


def make_marker(marker_cls, header, marker_id, position, orientation=(0.0, 0.0, 0.0, 1.0),
                size=0.15):
    """One interface ``Marker``: id, header, pose; a green flat cube of side ``size`` m."""
    m = marker_cls()
    m.header.stamp = header.stamp
    m.header.frame_id = header.frame_id
    m.ns = NAMESPACE
    m.id = int(marker_id)
    m.type = 1              # visualization_msgs/Marker.CUBE
    m.action = 0            # ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = [float(v) for v in position]
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = [float(v) for v in orientation]
    m.scale.x = m.scale.y = float(size)
    m.scale.z = 0.01
    m.color.g = m.color.a = 1.0
    return m


def markers_from_detections(result, header, marker_size=0.15, frame_id='', classes=None):
    """The MarkerArray of a :class:`aruco_detection.DetectionResult`.

    Parameters
    ----------
    result : DetectionResult
        Detections with poses (rows with a NaN position are left out).
    header : std_msgs/Header
        The image's header (stamp, optical frame).
    marker_size : float
        Drawn size, m.
    frame_id : str
        Overrides ``header.frame_id`` when not empty.
    classes : (Marker, MarkerArray) or None
        Message classes (default visualization_msgs').

    Returns
    -------
    MarkerArray (empty when nothing was detected)
    """
    from ar_markers_correction.vision.marker_pose import rvec_to_quaternion
    marker_cls, array_cls = classes or marker_array_classes()
    hdr = _Header(header.stamp, frame_id or header.frame_id)
    out = array_cls()
    for mid, _, rvec, tvec in result:
        if not all(math.isfinite(float(v)) for v in tvec):
            continue
        out.markers.append(make_marker(marker_cls, hdr, mid, tvec, rvec_to_quaternion(rvec),
                                       marker_size))
    return out


def markers_from_aruco_ros(msg, frame_id='', marker_size=0.15, classes=None):
    """Our interface from aruco_ros' ``aruco_msgs/MarkerArray`` (marker_publisher's
    ``~markers``).

    aruco_msgs/Marker is ``Header header, uint32 id, geometry_msgs/PoseWithCovariance pose,
    float64 confidence``; aruco_ros puts ``pose.pose`` in its reference frame (the camera's
    optical frame by default). Each output marker takes the input marker's header, or the
    array's when the marker's stamp is zero; ``frame_id`` overrides the frame when not empty.
    Markers with a non-finite position are left out. Duck-typed: any objects with those
    fields will do.

    Returns
    -------
    MarkerArray
    """
    marker_cls, array_cls = classes or marker_array_classes()
    out = array_cls()
    array_header = getattr(msg, 'header', None)
    for am in msg.markers:
        h = am.header
        stamp_zero = h.stamp.secs == 0 and h.stamp.nsecs == 0
        if stamp_zero and array_header is not None:
            h = array_header
        p = am.pose.pose.position
        q = am.pose.pose.orientation
        pos = (p.x, p.y, p.z)
        if not all(math.isfinite(float(v)) for v in pos):
            continue
        quat = (q.x, q.y, q.z, q.w)
        if (not all(math.isfinite(float(v)) for v in quat)
                or sum(float(v) ** 2 for v in quat) < 1e-12):
            quat = (0.0, 0.0, 0.0, 1.0)
        out.markers.append(make_marker(marker_cls, _Header(h.stamp, frame_id or h.frame_id),
                                       am.id, pos, quat, marker_size))
    return out


class _Header(object):
    """A header-like pair (stamp, frame_id)."""

    def __init__(self, stamp, frame_id):
        self.stamp = stamp
        self.frame_id = frame_id
