"""ROS message builders shared by the nodes and the offline runner (imports message modules).

One builder per message the package publishes from the core's plain values, so that a live
node and ``run_offline`` write the same fields: the EKF's pose (nav_msgs/Odometry with the
planar covariance), the noisy odometry, the landmark map (LandmarkArray), its rviz markers
(cylinder, id label, 95 % ellipse), paths, the corrected markers (PointArray) and the
parser of a PointArray into the pipeline's input; and the simulator's and the bag writers'
truth odometry, tf, detections and true marker map.
"""
import struct

import numpy as np
from geometry_msgs.msg import Point, PoseStamped, PoseWithCovarianceStamped, TransformStamped
from nav_msgs.msg import Odometry, Path
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from ar_markers_correction.msg import BetterPoints, Landmark, LandmarkArray, PointArray
from ar_markers_correction.core.transforms import (ellipse_points, planar_covariance_6x6,
                                                   quaternion_to_yaw, yaw_to_quaternion)

#: (r, g, b, a) of the landmark cylinders and ellipses (magenta).
LANDMARK_COLOR = (1.0, 0.1, 0.8, 1.0)
#: Variance of z, roll and pitch in the EKF's pose messages (fixed by the planar model).
PLANAR_FIXED_VARIANCE = 1e-9


def _set_pose(pose_msg, pose):
    """Fill a geometry_msgs/Pose from a planar ``(x, y, yaw)``."""
    pose_msg.position.x, pose_msg.position.y = float(pose[0]), float(pose[1])
    o = pose_msg.orientation
    o.x, o.y, o.z, o.w = yaw_to_quaternion(pose[2])


def _pose_fields(pose, cov, vel, vcov):
    """The 85 doubles of :func:`pose_msg` after its header: position, orientation, pose
    covariance (36), twist (linear, angular), twist covariance (36)."""
    return ([float(pose[0]), float(pose[1]), 0.0] + list(yaw_to_quaternion(pose[2]))
            + planar_covariance_6x6(cov, PLANAR_FIXED_VARIANCE)
            + [float(vel[0]), float(vel[1]), 0.0, 0.0, 0.0, float(vel[2])]
            + planar_covariance_6x6(vcov, PLANAR_FIXED_VARIANCE))


def _noisy_fields(pose, cov, v, w, twist_cov):
    """The 85 doubles of :func:`noisy_odometry_msg` after its header."""
    return ([float(pose[0]), float(pose[1]), 0.0] + list(yaw_to_quaternion(pose[2]))
            + planar_covariance_6x6(cov, 0.0) + [float(v), 0.0, 0.0, 0.0, 0.0, float(w)]
            + (list(twist_cov) if type(twist_cov) is tuple else [float(c) for c in twist_cov]))


def _fill_odometry(msg, stamp, frame, child_frame, f):
    """Set an Odometry's header, child frame and the 85 doubles ``f``."""
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.child_frame_id = child_frame
    p, tw = msg.pose.pose, msg.twist.twist
    p.position.x, p.position.y, p.position.z = f[0:3]
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = f[3:7]
    msg.pose.covariance = f[7:43]
    tw.linear.x, tw.linear.y, tw.linear.z = f[43:46]
    tw.angular.x, tw.angular.y, tw.angular.z = f[46:49]
    msg.twist.covariance = f[49:85]
    return msg


_UINT32 = struct.Struct('<I')
_ODOMETRY_HEAD = struct.Struct('<3I')
_ODOMETRY_BODY = struct.Struct('<85d')


def _odometry_bytes(stamp, frame, child_frame, f):
    """ROS serialization of the Odometry :func:`_fill_odometry` makes (seq 0)."""
    a, b = frame.encode('utf-8'), child_frame.encode('utf-8')
    return b''.join((_ODOMETRY_HEAD.pack(0, stamp.secs, stamp.nsecs), _UINT32.pack(len(a)), a,
                     _UINT32.pack(len(b)), b, _ODOMETRY_BODY.pack(*f)))


def pose_msg(stamp, frame, child_frame, pose, cov, vel, vcov):
    """nav_msgs/Odometry of a planar pose (3,) + covariance (3, 3) and twist + covariance;
    z, roll and pitch get :data:`PLANAR_FIXED_VARIANCE`."""
    return _fill_odometry(Odometry(), stamp, frame, child_frame,
                          _pose_fields(pose, cov, vel, vcov))


def pose_msg_bytes(stamp, frame, child_frame, pose, cov, vel, vcov):
    """The serialized :func:`pose_msg` (bytes, what a bag stores), built without a message
    object."""
    return _odometry_bytes(stamp, frame, child_frame, _pose_fields(pose, cov, vel, vcov))


def pose_with_covariance_msg(odometry):
    """geometry_msgs/PoseWithCovarianceStamped of an Odometry's header and pose (AMCL's
    ``amcl_pose``)."""
    out = PoseWithCovarianceStamped()
    out.header = odometry.header
    out.pose = odometry.pose
    return out


def planar_pose_of(msg):
    """``(pose (3,), cov (3, 3))``: x, y, yaw of a geometry_msgs/PoseWithCovariance and the
    entries 0, 1, 5 (x, y, yaw) of its 6 × 6 row-major covariance; the values as they are
    (non-finite ones included: the caller checks)."""
    p, q = msg.pose.position, msg.pose.orientation
    quat = np.array([q.x, q.y, q.z, q.w], dtype=float)
    norm = float(np.linalg.norm(quat)) if np.all(np.isfinite(quat)) else float('nan')
    yaw = quaternion_to_yaw(quat / norm) if norm > 0.0 else float('nan')
    C = np.array(msg.covariance, dtype=float).reshape(6, 6)
    return np.array([p.x, p.y, yaw], dtype=float), C[np.ix_([0, 1, 5], [0, 1, 5])]


def transform_msg(stamp, frame, child_frame, pose):
    """geometry_msgs/TransformStamped ``frame`` → ``child_frame`` of a planar pose."""
    tf = TransformStamped()
    tf.header.stamp = stamp
    tf.header.frame_id = frame
    tf.child_frame_id = child_frame
    tf.transform.translation.x, tf.transform.translation.y = float(pose[0]), float(pose[1])
    r = tf.transform.rotation
    r.x, r.y, r.z, r.w = yaw_to_quaternion(pose[2])
    return tf


def noisy_odometry_msg(stamp, frame, child_frame, pose, cov, v, w, twist_cov):
    """nav_msgs/Odometry of ``odomNoise``: the integrated noisy pose with its covariance
    (x, y, yaw; 0 elsewhere) and the noisy twist ``(v, 0, w)`` with ``twist_cov`` (36)."""
    return _fill_odometry(Odometry(), stamp, frame, child_frame,
                          _noisy_fields(pose, cov, v, w, twist_cov))


def noisy_odometry_bytes(stamp, frame, child_frame, pose, cov, v, w, twist_cov):
    """The serialized :func:`noisy_odometry_msg` (bytes), built without a message object."""
    return _odometry_bytes(stamp, frame, child_frame, _noisy_fields(pose, cov, v, w, twist_cov))


def landmark_array(stamp, frame, entries):
    """ar_markers_correction/LandmarkArray of ``(id, mean (2,), cov (2, 2), observations)``
    entries."""
    arr = LandmarkArray()
    arr.header.stamp = stamp
    arr.header.frame_id = frame
    for mid, mean, cov, n in entries:
        lm = Landmark()
        lm.id = int(mid)
        lm.position.x, lm.position.y = float(mean[0]), float(mean[1])
        lm.covariance = [float(v) for v in np.asarray(cov).reshape(-1)]
        lm.observations = int(n)
        arr.landmarks.append(lm)
    return arr


def map_msg(stamp, frame, entries):
    """LandmarkArray of a pipeline's ``map_entries()`` (``{id: (mean, cov, observations)}``)."""
    return landmark_array(stamp, frame, ((mid, m, c, n) for mid, (m, c, n) in entries.items()))


def smoothed_map_msg(stamp, frame, run):
    """LandmarkArray of a :class:`smoother.SmoothedRun`'s map (``observations``: the
    sightings inside the smoother's gate)."""
    return landmark_array(stamp, frame, (
        (mid, mean, cov, run.observations.get(int(mid), 0))
        for mid, (mean, cov) in run.landmarks.items()))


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
    body.pose.position.x, body.pose.position.y = float(mean[0]), float(mean[1])
    body.pose.position.z = 0.1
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


def landmark_marker_array(stamp, frame, arr):
    """MarkerArray of a LandmarkArray: DELETEALL first (rviz drops what is no longer in the
    map, after a reset), then :func:`landmark_markers` of each landmark."""
    clear = Marker()
    clear.header.stamp = stamp
    clear.header.frame_id = frame
    clear.action = Marker.DELETEALL
    markers = MarkerArray(markers=[clear])
    for lm in arr.landmarks:
        markers.markers.extend(landmark_markers(
            stamp, frame, lm.id, (lm.position.x, lm.position.y), np.reshape(lm.covariance, (2, 2))))
    return markers


def path_msg(stamp, frame, stamped_poses):
    """nav_msgs/Path of ``(rospy.Time, (x, y, yaw))`` pairs."""
    path = Path()
    path.header.stamp = stamp
    path.header.frame_id = frame
    for t, p in stamped_poses:
        ps = PoseStamped()
        ps.header.stamp = t
        ps.header.frame_id = frame
        _set_pose(ps.pose, p)
        path.poses.append(ps)
    return path


def points_msg(stamp, frame, corrected):
    """ar_markers_correction/PointArray of corrected markers (``id``, ``position`` (3,),
    ``deviation`` (3,)) in ``frame``."""
    out = PointArray()
    for marker in corrected:
        bp = BetterPoints()
        bp.id = int(marker.id)
        for field, vec in ((bp.position, marker.position), (bp.deviation, marker.deviation)):
            field.header.stamp = stamp
            field.header.frame_id = frame
            field.point.x, field.point.y, field.point.z = [float(c) for c in vec]
        out.points.append(bp)
    return out


_POINT_HEAD = struct.Struct('<3I')
_POINT_ID = struct.Struct('<i')
_POINT_XYZ = struct.Struct('<3d')


def points_msg_bytes(stamp, frame, corrected):
    """The serialized :func:`points_msg` (bytes, what a bag stores), built without message
    objects: per point the id, then position and deviation as PointStamped (header seq 0,
    ``stamp``, ``frame``; x, y, z)."""
    f = frame.encode('utf-8')
    header = b''.join((_POINT_HEAD.pack(0, stamp.secs, stamp.nsecs), _UINT32.pack(len(f)), f))
    parts = [_UINT32.pack(len(corrected))]
    for marker in corrected:
        parts += [_POINT_ID.pack(int(marker.id)), header,
                  _POINT_XYZ.pack(*[float(c) for c in marker.position]), header,
                  _POINT_XYZ.pack(*[float(c) for c in marker.deviation])]
    return b''.join(parts)


def markers_from_points(msg, base_frame):
    """The pipeline's marker list from a PointArray: ``([(id, xy, cov)], [(id, frame)])``;
    a point whose frame is not ``base_frame`` is left out and reported in the second list."""
    markers, wrong = [], []
    for p in msg.points:
        frame = p.position.header.frame_id.lstrip('/')
        if frame != base_frame:
            wrong.append((p.id, frame))
            continue
        sx, sy = p.deviation.point.x, p.deviation.point.y
        markers.append((p.id, [p.position.point.x, p.position.point.y],
                        np.array([[sx * sx, 0.0], [0.0, sy * sy]])))     # diag(σx², σy²)
    return markers, wrong


# -- simulated and converted runs (sim_node, sim_bag, mrclam_bag) ---------------------
#: Epoch (s) of simulated and converted bags: a stamp t of a run is ``SIM_T0 + t`` (a stamp of 0
#: means "latest" to tf).
SIM_T0 = 1.6e9
TRUTH_SIGMA = 1e-4  # m / rad: nominal covariance of the ground truth in /odom


def sim_stamp(t):
    """rospy.Time of the run time ``t`` (s)."""
    import rospy         # here: the offline runner, which needs no rospy, imports this module
    return rospy.Time.from_sec(SIM_T0 + float(t))


def truth_odometry_msg(t, pose, twist):
    """nav_msgs/Odometry ``odom`` → ``base_link`` of a true pose ``(x, y, yaw)`` and twist
    ``(v, w)`` at run time ``t``, with the nominal covariance :data:`TRUTH_SIGMA`²."""
    m = Odometry()
    m.header.stamp = sim_stamp(t)
    m.header.frame_id = 'odom'
    m.child_frame_id = 'base_link'
    m.pose.pose.position.x, m.pose.pose.position.y = float(pose[0]), float(pose[1])
    q = yaw_to_quaternion(float(pose[2]))
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = q
    cov = [0.0] * 36
    for i in (0, 7, 14, 21, 28, 35):
        cov[i] = TRUTH_SIGMA ** 2
    m.pose.covariance = cov
    m.twist.twist.linear.x = float(twist[0])
    m.twist.twist.angular.z = float(twist[1])
    m.twist.covariance = cov
    return m


def odom_tf_msg(odom):
    """tf2_msgs/TFMessage of an Odometry's ``frame_id`` → ``child_frame_id``."""
    tf = TransformStamped()
    tf.header = odom.header
    tf.child_frame_id = odom.child_frame_id
    p = odom.pose.pose
    tf.transform.translation.x, tf.transform.translation.y = p.position.x, p.position.y
    tf.transform.rotation = p.orientation
    return TFMessage([tf])


def detections_msg(t, detections, frame_id):
    """The detector's MarkerArray of ``(id, x, y, z)`` detections in ``frame_id`` at run time
    ``t`` (what ``/ar_detector/ar_markers`` carries)."""
    arr = MarkerArray()
    for mid, x, y, z in detections:
        m = Marker()
        m.header.stamp = sim_stamp(t)
        m.header.frame_id = frame_id
        m.ns = 'aruco'
        m.id = int(mid)
        m.type = Marker.CUBE
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = 0.15
        m.scale.z = 0.01
        m.color.g = m.color.a = 1.0
        arr.markers.append(m)
    return arr


def truth_markers_msg(t, ids, xyz, frame_id='map'):
    """The true marker map as a MarkerArray (cubes + id labels)."""
    arr = MarkerArray()
    for mid, p in zip(ids, xyz):
        for ns, kind in (('truth', Marker.CUBE), ('truth_labels', Marker.TEXT_VIEW_FACING)):
            m = Marker()
            m.header.stamp = sim_stamp(t)
            m.header.frame_id = frame_id
            m.ns, m.id, m.type = ns, int(mid), kind
            m.pose.position.x, m.pose.position.y = float(p[0]), float(p[1])
            m.pose.position.z = float(p[2]) if kind == Marker.CUBE else float(p[2]) + 0.3
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = 0.1
            m.color.g = m.color.b = 0.8
            m.color.a = 1.0
            if kind == Marker.TEXT_VIEW_FACING:
                m.text = 'true %d' % int(mid)
            arr.markers.append(m)
    return arr
