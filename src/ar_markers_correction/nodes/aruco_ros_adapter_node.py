"""aruco_ros adapter (node ``aruco_ros_adapter``, executable aruco_ros_adapter.py).

For a robot that runs aruco_ros' ``marker_publisher`` instead of our OpenCV detector: it
republishes aruco_ros' ``aruco_msgs/MarkerArray`` as our interface, the
visualization_msgs/MarkerArray on ``/ar_detector/ar_markers`` (conversion:
:func:`detection_msgs.markers_from_aruco_ros`). ``aruco_msgs`` is imported when the node
starts, not with the package: it is not in Debian, and the rest of the package must not need
it. Run marker_publisher with ``reference_frame`` empty (or the camera's optical frame) so
the positions are in the optical frame, as the corrector expects.

ROS Parameters
--------------
~frame_id : str, ''
    Frame of the published markers; '' = each marker's own header frame.
~marker_size : float, 0.15
    Drawn size of the markers, m (rviz only).

Subscribers
-----------
aruco_markers (aruco_msgs/MarkerArray), remapped to /aruco_marker_publisher/markers

Publishers
----------
/ar_detector/ar_markers (visualization_msgs/MarkerArray)
"""
import rospy
from visualization_msgs.msg import Marker, MarkerArray

from ar_markers_correction.nodes.detection_msgs import markers_from_aruco_ros
from ar_markers_correction.nodes import params
from ar_markers_correction.nodes.ros_util import get_params

DEFAULTS = params.ARUCO_ROS_ADAPTER.defaults()


def import_aruco_msgs():
    """``aruco_msgs.msg.MarkerArray``, or ImportError with how to get it."""
    try:
        from aruco_msgs.msg import MarkerArray as ArucoMarkerArray
    except ImportError as err:
        raise ImportError('aruco_msgs is not installed (%s): install aruco_ros '
                          '(ros-noetic-aruco-ros) or use detector:=opencv' % (err,))
    return ArucoMarkerArray


class ArucoRosAdapterNode(object):
    """aruco_msgs/MarkerArray in, our MarkerArray out."""

    def __init__(self, aruco_array_cls=None):
        self.cfg = get_params(DEFAULTS)
        cls = aruco_array_cls or import_aruco_msgs()
        self.forwarded = 0
        self.pub = rospy.Publisher('/ar_detector/ar_markers', MarkerArray, queue_size=10)
        self.sub = rospy.Subscriber('aruco_markers', cls, self.on_markers, queue_size=10)
        rospy.loginfo('aruco_ros_adapter: %s -> %s', self.sub.resolved_name, self.pub.resolved_name)

    def on_markers(self, msg):
        out = markers_from_aruco_ros(msg, self.cfg['frame_id'], float(self.cfg['marker_size']),
                                     classes=(Marker, MarkerArray))
        self.pub.publish(out)
        self.forwarded += 1

    def spin(self):
        rospy.spin()
        rospy.loginfo('aruco_ros_adapter: forwarded %d arrays', self.forwarded)


def main():
    rospy.init_node('aruco_ros_adapter')
    try:
        node = ArucoRosAdapterNode()
    except (ImportError, ValueError) as err:
        rospy.logfatal('aruco_ros_adapter: %s', err)
        raise SystemExit(1)
    node.spin()
