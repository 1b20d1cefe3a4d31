"""Read a recorded run from a rosbag into plain numpy data for :mod:`evaluate`.

The only module of the evaluation tools that imports ``rosbag``. Messages are read with the
definitions stored in the bag, so the package's messages need not be importable.

Topics understood (by message type, whatever their names)
---------------------------------------------------------
nav_msgs/Odometry
    A trajectory: ``header.stamp`` (not the bag time), position x, y, yaw of the orientation,
    and the (x, y, yaw) block of ``pose.covariance`` (rows/columns 0, 1, 5).
geometry_msgs/PoseWithCovarianceStamped, geometry_msgs/PoseStamped
    The same (PoseStamped without covariance).
ar_markers_correction/LandmarkArray
    A landmark map; the LAST message is the final map. ``covariance`` is row-major 2x2.
visualization_msgs/MarkerArray
    A marker map (the true markers ``sim_bag`` writes on ``/ground_truth/markers``): markers
    with action ADD that are not text; only those of namespace ``truth`` when there are any.
"""
import numpy as np
import rosbag

from ar_markers_correction.evaluation.tum import quaternions_to_yaw

TRAJECTORY_TYPES = ('nav_msgs/Odometry', 'geometry_msgs/PoseWithCovarianceStamped',
                    'geometry_msgs/PoseStamped')
MAP_TYPES = ('ar_markers_correction/LandmarkArray', 'visualization_msgs/MarkerArray')
_COV_INDEX = [0, 1, 5]          # x, y, yaw in a row-major 6x6 ROS pose covariance
_TEXT_VIEW_FACING = 9           # visualization_msgs/Marker.TEXT_VIEW_FACING
_ADD = 0                        # visualization_msgs/Marker.ADD


class BagReadError(ValueError):
    """A bag that cannot be read, or lacks what was asked for (the message says which)."""


def bag_topics(path):
    """``{topic: (message type, message count)}`` of the bag ``path``."""
    try:
        with rosbag.Bag(path, 'r') as bag:
            info = bag.get_type_and_topic_info().topics
    except (IOError, OSError, rosbag.ROSBagException) as err:
        raise BagReadError('%s: cannot read the bag (%s)' % (path, err))
    return dict((k, (v.msg_type, v.message_count)) for k, v in info.items())


def _empty_track(topic, msg_type):
    return {'topic': topic, 'type': msg_type, 'frame_id': '', 't': [], 'xy': [], 'q': [],
            'cov': [], 'has_cov': False}


def _add_pose(track, msg):
    if track['type'] == 'nav_msgs/Odometry':
        pose, cov = msg.pose.pose, msg.pose.covariance
    elif track['type'] == 'geometry_msgs/PoseWithCovarianceStamped':
        pose, cov = msg.pose.pose, msg.pose.covariance
    else:
        pose, cov = msg.pose, None
    track['frame_id'] = track['frame_id'] or msg.header.frame_id
    track['t'].append(msg.header.stamp.to_sec())
    track['xy'].append((pose.position.x, pose.position.y))
    o = pose.orientation
    track['q'].append((o.x, o.y, o.z, o.w))
    if cov is not None:
        c = np.asarray(cov, dtype=float).reshape(6, 6)[np.ix_(_COV_INDEX, _COV_INDEX)]
        track['cov'].append(c)
        track['has_cov'] = track['has_cov'] or bool(np.any(c != 0.0))


def _finish_track(track):
    """Arrays in message order: ``t`` (N,), ``poses`` (N, 3), ``covariances`` (N, 3, 3) or None
    (when the topic carries no covariance, or only zeros: unknown)."""
    n = len(track['t'])
    out = {'topic': track['topic'], 'type': track['type'], 'frame_id': track['frame_id'],
           'n_messages': n, 't': np.asarray(track['t'], dtype=float).reshape(n)}
    xy = np.asarray(track['xy'], dtype=float).reshape(n, 2)
    yaw = quaternions_to_yaw(np.asarray(track['q'], dtype=float).reshape(n, 4)) if n else \
        np.zeros(0)
    out['poses'] = np.column_stack([xy, yaw]).reshape(n, 3)
    out['covariances'] = (np.asarray(track['cov'], dtype=float).reshape(n, 3, 3)
                          if track['has_cov'] else None)
    return out


def _landmarks(msg):
    """``{id: (mean (2,), cov (2, 2))}`` of a LandmarkArray message."""
    out = {}
    for lm in msg.landmarks:
        out[int(lm.id)] = (np.array([lm.position.x, lm.position.y], dtype=float),
                           np.asarray(lm.covariance, dtype=float).reshape(2, 2))
    return out


def _marker_positions(msg):
    """``{id: (x, y, z)}`` of the non-text markers of a MarkerArray message."""
    markers = [m for m in msg.markers if m.action == _ADD and m.type != _TEXT_VIEW_FACING]
    if any(m.ns == 'truth' for m in markers):
        markers = [m for m in markers if m.ns == 'truth']
    return dict((int(m.id), np.array([m.pose.position.x, m.pose.position.y,
                                      m.pose.position.z], dtype=float)) for m in markers)


def read_run(path, trajectory_topics, map_topics=()):
    """Read trajectories and maps from one bag in a single pass.

    Parameters
    ----------
    path : str
        The bag.
    trajectory_topics : dict
        ``{name: topic}`` of the trajectories wanted (e.g. ``{'truth': '/odom'}``); a topic
        absent from the bag gives ``None`` for its name.
    map_topics : dict
        ``{name: topic}`` of landmark / marker maps wanted; each gives the content of the LAST
        message on the topic (``{id: (mean, cov)}`` for a LandmarkArray, ``{id: (x, y, z)}``
        for a MarkerArray), ``None`` when the topic is absent.

    Returns
    -------
    dict
        ``{'path', 'topics': {topic: [type, count]}, name: track or map or None, ...}`` where a
        track is a dict ``topic, type, frame_id, n_messages, t (N,), poses (N, 3),
        covariances (N, 3, 3) or None``, in message order (unsorted), and each map entry is
        accompanied by ``name + '_stamp'`` (s) and ``name + '_type'``.

    Raises
    ------
    BagReadError
        When the bag cannot be read, or a wanted topic has a type this reader does not know.
    """
    topics = bag_topics(path)
    tracks, by_topic = _route_topics(path, topics, trajectory_topics, map_topics)
    last = {}
    try:
        with rosbag.Bag(path, 'r') as bag:
            for topic, msg, _ in bag.read_messages(topics=sorted(by_topic)):
                for kind, name in by_topic[topic]:
                    if kind == 'track':
                        _add_pose(tracks[name], msg)
                    else:
                        last[name] = msg
    except (IOError, OSError, rosbag.ROSBagException) as err:
        raise BagReadError('%s: cannot read the bag (%s)' % (path, err))
    out = {'path': path, 'topics': dict((k, [v[0], v[1]]) for k, v in topics.items())}
    for name in trajectory_topics:
        out[name] = _finish_track(tracks[name]) if name in tracks else None
    for name, topic in dict(map_topics).items():
        _put_map(out, name, last.get(name), topics[topic][0] if topic in topics else None)
    return out


def _route_topics(path, topics, trajectory_topics, map_topics):
    """The empty tracks ``{name: track}`` of :func:`read_run` and, per topic in the bag, what
    reads it: ``{topic: [('track' or 'map', name), ...]}``.

    Raises
    ------
    BagReadError
        When a wanted topic has a type this reader does not know.
    """
    tracks, by_topic = {}, {}
    for name, topic in dict(trajectory_topics).items():
        if topic in topics:
            msg_type = topics[topic][0]
            if msg_type not in TRAJECTORY_TYPES:
                raise BagReadError('%s: topic %s is a %s, expected one of %s' % (
                    path, topic, msg_type, ', '.join(TRAJECTORY_TYPES)))
            tracks[name] = _empty_track(topic, msg_type)
            by_topic.setdefault(topic, []).append(('track', name))
    for name, topic in dict(map_topics).items():
        if topic in topics:
            msg_type = topics[topic][0]
            if msg_type not in MAP_TYPES:
                raise BagReadError('%s: topic %s is a %s, expected one of %s' % (
                    path, topic, msg_type, ', '.join(MAP_TYPES)))
            by_topic.setdefault(topic, []).append(('map', name))
    return tracks, by_topic


def _put_map(out, name, msg, msg_type):
    """Set ``out[name]``, ``out[name + '_stamp']`` and ``out[name + '_type']`` from the last
    map message ``msg`` of type ``msg_type`` (all None when ``msg`` is None)."""
    if msg is None:
        out[name] = out[name + '_stamp'] = out[name + '_type'] = None
        return
    out[name + '_type'] = msg_type
    if msg_type == 'ar_markers_correction/LandmarkArray':
        out[name] = _landmarks(msg)
        out[name + '_stamp'] = msg.header.stamp.to_sec()
    else:
        out[name] = _marker_positions(msg)
        out[name + '_stamp'] = (msg.markers[0].header.stamp.to_sec() if msg.markers
                                else None)
