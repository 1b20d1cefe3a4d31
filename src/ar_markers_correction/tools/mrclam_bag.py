"""An MRCLAM conversion as a bag with the pipeline's topics, and such a bag read back.

:func:`write_bag` writes a :class:`~ar_markers_correction.datasets.mrclam.Conversion` (the
conversion's decisions are in :mod:`ar_markers_correction.datasets.mrclam`) with the topics
and message layout of :mod:`~ar_markers_correction.tools.sim_bag`; :func:`bag_events` reads it
back as :func:`~ar_markers_correction.datasets.mrclam.events` (in bag stamps).
"""
import numpy as np
import rosbag
from visualization_msgs.msg import MarkerArray

from ar_markers_correction.core.transforms import quaternion_to_yaw
from ar_markers_correction.datasets.mrclam import CAMERA_FRAME, frames
from ar_markers_correction.nodes import messages

TOPICS = {'odom': '/odom', 'tf': '/tf', 'markers': '/ar_detector/ar_markers',
          'truth': '/ground_truth/odom', 'truth_map': '/ground_truth/markers'}
#: README noise of the commands (σ = a|u| + b), written as /odom's twist covariance.
README_TWIST_SIGMA = {'v': (0.5, 0.01), 'w': (0.05, 0.04)}


def _bag_items(conv):
    """The messages to write as ``(t, order, kind, payload)`` in time order (at equal stamps:
    odometry, truth, markers); truth only within the commands' span."""
    items = []
    for k in range(len(conv.odom_t)):
        items.append((conv.odom_t[k], 0, 'odom', k))
    for k in range(len(conv.truth_t)):
        if conv.odom_t[0] <= conv.truth_t[k] <= conv.odom_t[-1]:
            items.append((conv.truth_t[k], 1, 'truth', k))
    for t, dets in frames(conv.sightings):
        items.append((t, 2, 'markers', dets))
    items.sort(key=lambda it: (it[0], it[1]))
    return items


def _command_msg(conv, k, t):
    """/odom of command ``k`` at the bag-relative time ``t`` (s): the dead-reckoned pose (no
    covariance), the command as the twist with the :data:`README_TWIST_SIGMA` covariance."""
    m = messages.truth_odometry_msg(t, conv.dead_reckoning[k], (conv.odom_v[k], conv.odom_w[k]))
    m.pose.covariance = [0.0] * 36
    av, bv = README_TWIST_SIGMA['v']
    aw, bw = README_TWIST_SIGMA['w']
    cov = [0.0] * 36
    cov[0] = (av * abs(conv.odom_v[k]) + bv) ** 2
    cov[35] = (aw * abs(conv.odom_w[k]) + bw) ** 2
    m.twist.covariance = cov
    return m


def _write_truth_map(bag, conv, t):
    """The latched ``/ground_truth/markers`` of the landmark map at the bag-relative ``t``."""
    ids = sorted(conv.landmarks)
    xyz = [(conv.landmarks[i][0], conv.landmarks[i][1], 0.0) for i in ids]
    bag.write(TOPICS['truth_map'], messages.truth_markers_msg(t, ids, xyz), messages.sim_stamp(t),
              connection_header={'latching': '1', 'topic': TOPICS['truth_map'],
                                 'type': 'visualization_msgs/MarkerArray',
                                 'md5sum': MarkerArray._md5sum,
                                 'message_definition': MarkerArray._full_text})


def write_bag(conv, path, progress=None):
    """Write a :class:`Conversion` as a bag with the pipeline's topics.

    * ``/odom`` (nav_msgs/Odometry, ``odom`` → ``base_link``, every command): the command as
      the twist (covariance: the README's σv = 0.5|v| + 0.01, σw = 0.05|w| + 0.04), the
      dead-reckoned pose; ``/tf`` ``odom`` → ``base_link`` at the same stamps;
    * ``/ar_detector/ar_markers`` (visualization_msgs/MarkerArray, frame
      :data:`~ar_markers_correction.datasets.mrclam.CAMERA_FRAME`): one per sighting stamp,
      marker id = landmark subject, position in the optical frame;
    * ``/ground_truth/odom`` (nav_msgs/Odometry, ``map`` → ``base_link``): Vicon;
    * ``/ground_truth/markers`` (latched, once): the landmark map (``sim_bag`` layout).

    Stamps: :data:`messages.SIM_T0` + (t − ``conv.t_start``); LZ4-compressed (a robot is ~100 MB
    uncompressed). ``progress``, if given, is called with the fraction written. Returns the
    message counts per topic.
    """
    def rel(t):
        return float(t) - conv.t_start

    counts = dict((v, 0) for v in TOPICS.values())
    items = _bag_items(conv)
    with rosbag.Bag(path, 'w', compression=rosbag.Compression.LZ4) as bag:
        _write_truth_map(bag, conv, rel(conv.odom_t[0]))
        counts[TOPICS['truth_map']] += 1
        for n, (t, _, kind, payload) in enumerate(items):
            if kind == 'odom':
                m = _command_msg(conv, payload, rel(t))
                bag.write(TOPICS['odom'], m, m.header.stamp)
                bag.write(TOPICS['tf'], messages.odom_tf_msg(m), m.header.stamp)
                counts[TOPICS['tf']] += 1
            elif kind == 'truth':
                m = messages.truth_odometry_msg(rel(t), conv.truth_pose[payload], (0.0, 0.0))
                m.header.frame_id = 'map'
                bag.write(TOPICS['truth'], m, m.header.stamp)
            else:
                m = messages.detections_msg(rel(t), payload, CAMERA_FRAME)
                bag.write(TOPICS['markers'], m, m.markers[0].header.stamp)
            counts[TOPICS[kind]] += 1
            if progress is not None and n % 5000 == 0:
                progress(n / float(len(items)))
    if progress is not None:
        progress(1.0)
    return counts


def bag_events(path):
    """:func:`datasets.mrclam.events` read back from a bag written by :func:`write_bag`
    (bag stamps, s).

    Returns
    -------
    (list, dict)
        The events, and the truth ``{'t': (M,), 'pose': (M, 3)}`` of ``/ground_truth/odom``
        and ``'landmarks'`` ``{id: (x, y)}`` of ``/ground_truth/markers``.
    """
    evs, tt, tp, lms = [], [], [], {}
    with rosbag.Bag(path) as bag:
        for topic, msg, _ in bag.read_messages([TOPICS['odom'], TOPICS['markers'],
                                                TOPICS['truth'], TOPICS['truth_map']]):
            if topic == TOPICS['markers']:
                if msg.markers:
                    evs.append((msg.markers[0].header.stamp.to_sec(), 1, (
                        'frame', msg.markers[0].header.stamp.to_sec(),
                        [(m.id, m.pose.position.x, m.pose.position.y, m.pose.position.z)
                         for m in msg.markers])))
                continue
            if topic == TOPICS['truth_map']:
                for m in msg.markers:
                    if m.ns == 'truth':
                        lms[int(m.id)] = (m.pose.position.x, m.pose.position.y)
                continue
            q = msg.pose.pose.orientation
            pose = (msg.pose.pose.position.x, msg.pose.pose.position.y,
                    quaternion_to_yaw((q.x, q.y, q.z, q.w)))
            t = msg.header.stamp.to_sec()
            if topic == TOPICS['truth']:
                tt.append(t)
                tp.append(pose)
            else:
                evs.append((t, 0, ('odom', t, (msg.twist.twist.linear.x,
                                               msg.twist.twist.angular.z), pose)))
    evs.sort(key=lambda e: (e[0], e[1]))
    return [e[2] for e in evs], {'t': np.array(tt), 'pose': np.array(tp).reshape(-1, 3),
                                 'landmarks': lms}


def bag_epoch():
    """Bag stamp (s) of the time origin ``t_start``: :data:`messages.SIM_T0`."""
    return messages.SIM_T0
