"""rviz view of the corrector's output (node ``corrected_markers_viz``).

``/correctedPosition`` is an ``ar_markers_correction/PointArray``, a custom message rviz cannot
draw. This thin wrapper republishes every frame of it as a ``visualization_msgs/MarkerArray``:
per detection a sphere at the corrected position, in the detection's own frame (``base_link``,
so rviz places it with tf at the detection's stamp), and its ArUco id as a text label beside it.
Each array starts with a DELETEALL, so only the last frame's detections are drawn; a
``~lifetime`` also clears them when the detections stop.

ROS Parameters
--------------
~lifetime : float, 1.0
    Seconds a detection stays drawn without a newer frame (0 = forever).
~diameter : float, 0.08
    Sphere diameter (m).
~height : float, 0.3
    z (m, in the detection's frame) the spheres are drawn at: above the landmark cylinders
    (0.2 m tall), which would hide them in a top-down view. Negative: the measured z.
~text_height : float, 0.1
    Label height (m); the label sits ``~label_offset`` (m, 0.12) beside the sphere (+y of its
    frame) so that a top-down view does not hide the sphere under its text.
~color : list of 4 float, [1.0, 0.85, 0.0, 1.0]
    Sphere colour (r, g, b, a), yellow by default (the landmarks are magenta).

Subscribers
-----------
/correctedPosition (ar_markers_correction/PointArray)

Publishers
----------
/correctedPosition/markers (visualization_msgs/MarkerArray)
    Namespaces 'detections' (spheres) and 'detection_ids' (labels), marker id = ArUco id.
"""
import rospy
from visualization_msgs.msg import Marker, MarkerArray

from ar_markers_correction.msg import PointArray

from ar_markers_correction.nodes import params
from ar_markers_correction.nodes.ros_util import get_params

DEFAULTS = params.CORRECTED_VIZ.defaults()


def detection_markers(msg, lifetime=1.0, diameter=0.08, height=0.3, text_height=0.1,
                      label_offset=0.12, color=(1.0, 0.85, 0.0, 1.0)):
    """MarkerArray drawing the detections of one PointArray (first marker: DELETEALL)."""
    out = MarkerArray()
    clear = Marker()
    clear.action = Marker.DELETEALL
    clear.header.frame_id = 'base_link'   # an empty frame; rviz ignores the frame of a DELETEALL
    if msg.points:
        clear.header = msg.points[0].position.header
    out.markers.append(clear)
    for p in msg.points:
        for ns, kind in (('detections', Marker.SPHERE), ('detection_ids', Marker.TEXT_VIEW_FACING)):
            m = Marker()
            m.header.stamp = p.position.header.stamp
            m.header.frame_id = p.position.header.frame_id
            m.ns, m.id, m.type, m.action = ns, int(p.id), kind, Marker.ADD
            m.lifetime = rospy.Duration(float(lifetime))
            m.pose.orientation.w = 1.0
            m.pose.position.x = float(p.position.point.x)
            m.pose.position.y = float(p.position.point.y)
            m.pose.position.z = float(p.position.point.z if height < 0 else height)
            if kind == Marker.SPHERE:
                m.scale.x = m.scale.y = m.scale.z = float(diameter)
                m.color.r, m.color.g, m.color.b, m.color.a = [float(c) for c in color]
            else:
                m.pose.position.y += float(label_offset)
                m.pose.position.z += float(diameter)
                m.scale.z = float(text_height)
                m.color.r, m.color.g, m.color.b = [float(c) for c in color[:3]]
                m.color.a = 1.0
                m.text = str(p.id)
            out.markers.append(m)
    return out


class CorrectedVizNode(object):
    def __init__(self):
        self.cfg = get_params(DEFAULTS)
        if len(self.cfg['color']) != 4:
            raise ValueError('~color must be [r, g, b, a], got %r' % (self.cfg['color'],))
        self.pub = rospy.Publisher('/correctedPosition/markers', MarkerArray, queue_size=10)
        self.sub = rospy.Subscriber('/correctedPosition', PointArray, self.on_points, queue_size=10)

    def on_points(self, msg):
        c = self.cfg
        self.pub.publish(detection_markers(msg, c['lifetime'], c['diameter'], c['height'],
                                           c['text_height'], c['label_offset'], c['color']))


def main():
    rospy.init_node('corrected_markers_viz')
    try:
        CorrectedVizNode()
    except ValueError as err:
        rospy.logfatal('corrected_markers_viz: %s', err)
        raise SystemExit(1)
    rospy.spin()
