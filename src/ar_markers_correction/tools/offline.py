"""Offline runner: a bag through the package's pipeline without a roscore, in stamp order.

The same cores the nodes wrap, through :class:`pipeline_runner.PipelineRunner`, and the same
message builders (:mod:`nodes.messages`) process the input in the
order of the message stamps, many times faster than real time. The output bag has the topics
of a live replay (``/odom``, ``/odomNoise``, ``/correctedPosition``, ``/turtlebotEKF/pose``,
``/turtlebotEKF/map``) and every ``/ground_truth/*`` topic of the input (the simulator's
``/ground_truth/markers``, MRCLAM's Vicon ``/ground_truth/odom``), so ``scripts/evaluate``
reads both alike. The map is written when its landmark set changes, at most every
``map_period`` seconds of stamps otherwise, and once at the end (the live node publishes it
after every frame; written so, a 30 min MRCLAM run made a 200 MB bag of maps).

Differences from a live replay (what the agreement test tolerates): live, a marker frame
reaches the EKF after the corrector's latency, possibly after newer odometry, and the pose
published after an update is the one at the newest odometry; the pipeline applies every
frame at its own stamp (see ``core.timeline``), so the estimate is the same up to that
ordering. The camera mount is the static transform ``corrector.launch`` would publish (the
``cam_*`` args).

Stamps: each ``/turtlebotEKF/pose`` carries the time the estimate refers to, the odometry
message's stamp plus the EKF's ``odom_delay`` (0 but for command-driven robots such as
MRCLAM's, where the pose after a command stamped ``t`` is the pose at ``t + odom_delay``);
``turtlebotEKF.py`` stamps its poses the same way.

Reading and writing: the input is read by :mod:`bag_format` (the index merged in
``rosbag``'s order, odometry fields read from the bytes, the other topics deserialized with
the installed or bag-generated classes; compressed, encrypted or unindexed bags by rosbag),
the output written by :class:`bag_format.BagWriter`, which writes the file ``rosbag.Bag``
would write, byte for byte; ``/odom`` is copied as read, ``/odomNoise`` and
``/turtlebotEKF/pose`` are packed with ``struct`` (``nodes.messages``' ``*_bytes``).

Smoothing (``smooth=True``, ``run_offline --smooth``): the EKF records its inputs and, at the
end of the bag, :meth:`core.pipeline.EkfSlamPipeline.smooth` re-estimates the whole run; the
output bag gets ``/turtlebotEKF/pose_smoothed`` (nav_msgs/Odometry, one per
``/turtlebotEKF/pose``, same stamps, the smoothed pose and its marginal covariance; twist
left zero) and ``/turtlebotEKF/map_smoothed`` (LandmarkArray), so that ``scripts/evaluate
--estimate-topic /turtlebotEKF/pose_smoothed --map-topic /turtlebotEKF/map_smoothed``
scores the smoothed run like the filter's.
"""
import os
import struct

import genpy
import genpy.dynamic
import genpy.message
import numpy as np

from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.pipeline_runner import PipelineRunner
from ar_markers_correction.core.transforms import planar_covariance_6x6, quaternion_to_yaw
from ar_markers_correction.tools import bag_format
from nav_msgs.msg import Odometry

from ar_markers_correction.msg import PointArray
from ar_markers_correction.nodes.messages import (map_msg, noisy_odometry_bytes,
                                                  points_msg_bytes, pose_msg, pose_msg_bytes,
                                                  smoothed_map_msg)


#: Input topics copied to the output as they are (the ground truth of a recorded run).
TRUTH_PREFIX = '/ground_truth/'


#: nav_msgs/Odometry, whose fields :func:`_odometry_fields` reads from the bytes.
ODOMETRY_MD5 = 'cd5e73d190d741a2f92e81eda573aca7'
_U32 = struct.Struct('<L')
_STAMP = struct.Struct('<LL')
_POSE = struct.Struct('<2d8x4d')            # position x, y (z skipped), orientation x y z w
_TWIST = struct.Struct('<d32xd')            # linear x, angular z


class OdomInput(object):
    """What the runner takes of one odometry message: ``stamp`` (a ``genpy.Time``), ``v``,
    ``w`` (twist linear x, angular z), ``pose`` ``(x, y, yaw)``, and ``raw``, the input's
    record ``(type, bytes, md5sum, class)`` copied to the output."""

    __slots__ = ('stamp', 'v', 'w', 'pose', 'raw')

    def __init__(self, stamp, v, w, pose, raw):
        self.stamp, self.v, self.w, self.pose, self.raw = stamp, v, w, pose, raw

    @classmethod
    def of_message(cls, msg, raw):
        """From a deserialized nav_msgs/Odometry."""
        q = msg.pose.pose.orientation
        return cls(msg.header.stamp, msg.twist.twist.linear.x, msg.twist.twist.angular.z,
                   (msg.pose.pose.position.x, msg.pose.pose.position.y,
                    quaternion_to_yaw((q.x, q.y, q.z, q.w))), raw)


def _odometry_fields(data, raw):
    """An :class:`OdomInput` read from the serialized nav_msgs/Odometry ``data`` (the
    fields genpy's ``deserialize`` would give)."""
    secs, nsecs = _STAMP.unpack_from(data, 4)
    pos = 12 + 4 + _U32.unpack_from(data, 12)[0]          # after header.frame_id
    pos += 4 + _U32.unpack_from(data, pos)[0]             # after child_frame_id
    x, y, qx, qy, qz, qw = _POSE.unpack_from(data, pos)
    v, w = _TWIST.unpack_from(data, pos + 344)
    return OdomInput(genpy.Time(secs, nsecs), v, w,
                     (x, y, quaternion_to_yaw((qx, qy, qz, qw))), raw)


def _item(items, topic, msg, t, odom_topic, markers_topic):
    """Append the sorting item of one input message (see :func:`_input_messages`); ``t``:
    its bag time (a ``genpy.Time`` or ``(secs, nsecs)``)."""
    if topic == markers_topic:
        if not msg.markers:
            return
        stamp, order = msg.markers[0].header.stamp, 1
    elif topic == odom_topic:
        stamp, order = msg.stamp, 0
    else:
        stamp, order = t if isinstance(t, genpy.Time) else genpy.Time(*t), -1
    items.append((stamp.to_sec(), order, len(items), topic, msg))


_CLASSES = {}
_LAST_BAG = {}


def _read_bag(path):
    """:func:`bag_format.read_bag` of ``path``, kept for the next call on the same
    unchanged file (the runner reads the input up to three times)."""
    st = os.stat(path)
    key = (os.path.abspath(path), st.st_mtime_ns, st.st_size)
    if key not in _LAST_BAG:
        _LAST_BAG.clear()
        _LAST_BAG[key] = bag_format.read_bag(path)
    return _LAST_BAG[key]


def message_class(conn):
    """The message class of a :class:`bag_format.Connection` as ``rosbag`` makes it: the
    installed one when the bag holds its definition, else generated from the bag's
    definition (cached by md5sum)."""
    cls = _CLASSES.get(conn.md5sum)
    if cls is None:
        cls = _installed_class(conn)
        if cls is None:
            cls = genpy.dynamic.generate_dynamic(conn.type, conn.definition)[conn.type]
        _CLASSES[conn.md5sum] = cls
    return cls


def _installed_class(conn):
    """The installed message class of ``conn``'s type when it is the bag's (same md5sum and
    definition text: the class rosbag would generate), else None."""
    try:
        cls = genpy.message.get_message_class(conn.type)
    except (ImportError, ValueError, AttributeError):
        return None
    if cls is None or cls._md5sum != conn.md5sum or cls._full_text != conn.definition:
        return None
    return cls


def _input_messages(bag_path, odom_topic, markers_topic, truth_topics):
    """Input messages sorted by stamp; at equal stamps odometry goes first (as live).

    Items ``(stamp s, order, index, topic, message)``: an odometry message as an
    :class:`OdomInput`, the others deserialized. The bag is read by :mod:`bag_format`
    (odometry fields straight from the bytes) when it can, else by rosbag.
    """
    topics = set([odom_topic, markers_topic] + list(truth_topics))
    bag = _read_bag(bag_path)
    if bag is None:
        return _input_messages_rosbag(bag_path, odom_topic, markers_topic, topics)
    items = []
    for conn, data, secs, nsecs in bag_format.read_records(bag, topics):
        cls = message_class(conn)
        if conn.topic == odom_topic and conn.md5sum == ODOMETRY_MD5:
            msg = _odometry_fields(data, (conn.type, data, conn.md5sum, cls))
        else:
            msg = cls()
            msg.deserialize(data)
            if conn.topic == odom_topic:
                msg = OdomInput.of_message(msg, (conn.type, data, conn.md5sum, cls))
        _item(items, conn.topic, msg, (secs, nsecs), odom_topic, markers_topic)
    items.sort(key=lambda it: it[:3])
    return items


def _input_messages_rosbag(bag_path, odom_topic, markers_topic, topics):
    """:func:`_input_messages` read by rosbag (compressed, encrypted or unindexed bags)."""
    import rosbag
    items = []
    with rosbag.Bag(bag_path) as bag:
        for topic, rec, t in bag.read_messages(list(topics), raw=True):
            msg = rec[4]()
            msg.deserialize(rec[1])
            if topic == odom_topic:
                msg = OdomInput.of_message(msg, (rec[0], rec[1], rec[2], rec[4]))
            _item(items, topic, msg, t, odom_topic, markers_topic)
    items.sort(key=lambda it: it[:3])
    return items


def _raw(msg_class, data):
    """A record for ``rosbag.Bag.write(..., raw=True)``: ``data`` serialized ``msg_class``."""
    return (msg_class._type, data, msg_class._md5sum, msg_class)


class _Replay(object):
    """One offline run: the runner, the output bag (or None) and what the result collects."""

    def __init__(self, runner, out, odom_topic, map_period=0.5):
        self.runner = runner
        self.out = out
        self.odom_topic = odom_topic
        self.map_period = float(map_period)
        self.map_written = (None, None)       # (stamp (s), landmark count) of the last map
        self.map_due = None                   # stamp of an applied frame not yet written
        self.delay = genpy.Duration.from_sec(float(runner.ekf.option('odom_delay')))
        self.delay_s = self.delay.to_sec()
        sigma = runner.noise_params
        self.twist_cov = tuple(float(c) for c in planar_covariance_6x6(
            np.diag([sigma['sigma_v'] ** 2, 0.0, sigma['sigma_w'] ** 2]), 0.0))
        self.ts, self.poses, self.covs, self.ekf_t, self.stamps = [], [], [], [], []
        self._conns = {} if hasattr(out, 'write_data') else None

    def write(self, topic, msg, t, raw=False):
        if self.out:
            self.out.write(topic, msg, t, raw=raw)

    def write_raw(self, topic, record, t):
        """``record`` ``(type, bytes, md5sum, class)`` on ``topic`` at ``t`` (a
        :class:`bag_format.BagWriter`'s connection kept per topic)."""
        if self._conns is None:
            self.out.write(topic, record, t, raw=True)
            return
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._conns[topic] = self.out.connection(topic, record[0], record[2],
                                                            record[3]._full_text)
        self.out.write_data(conn, record[1], t.secs, t.nsecs)

    def odom(self, stamp, msg):
        """One /odom message (an :class:`OdomInput`) through odomNoise and the EKF; the
        outputs it causes."""
        noisy, result = self.runner.odom(stamp, msg.v, msg.w, msg.pose)
        if noisy is None or not result.status.used:
            return
        ekf = self.runner.ekf
        pose, cov = ekf.pose_floats()
        self.ts.append(stamp + self.delay_s)
        self.poses.append(pose)
        self.covs.append(cov)
        self.ekf_t.append(ekf.odom_time())
        t = msg.stamp
        pose_stamp = t + self.delay if self.delay else t
        self.stamps.append(pose_stamp)
        if self.out:
            applied = result.last_applied()
            if applied is not None:
                self.map_at(applied, t)
            self.write_raw(self.odom_topic, msg.raw, t)
            npose, ncov, v, w = noisy
            if self.runner.noisy is not None:    # no odomNoise node, no /odomNoise (as live)
                self.write_raw('/odomNoise', _raw(Odometry, noisy_odometry_bytes(
                    t, 'odom_noise', 'base_link', npose, ncov, v, w, self.twist_cov)), t)
            self.write_raw('/turtlebotEKF/pose', _raw(Odometry, pose_msg_bytes(
                pose_stamp, 'map', 'base_link', pose, cov, *ekf.motion.estimate_floats())), t)

    def frame(self, stamp, msg):
        """One detector frame through the corrector (as dataGetter.py) and the EKF."""
        corrected = self.runner.correct([(m.id, m.pose.position.x, m.pose.position.y,
                                          m.pose.position.z) for m in msg.markers])
        if not corrected:
            return
        mstamp = msg.markers[0].header.stamp
        result = self.runner.frame(stamp, corrected)
        if self.out:
            self.write_raw('/correctedPosition', _raw(PointArray, points_msg_bytes(
                mstamp, 'base_link', corrected)), mstamp)
        if result.status is Status.OK and self.out:
            self.map_at(mstamp.to_sec(), mstamp)

    def map_at(self, stamp, t, final=False):
        """The map after a frame stamped ``stamp`` (s), written at bag time ``t`` when its
        landmark set changed, ``map_period`` passed since the last one, or ``final``."""
        n = self.runner.ekf.landmark_count()
        last, last_n = self.map_written
        if not (final or n != last_n or last is None or stamp - last >= self.map_period):
            self.map_due = (stamp, t)
            return
        self.write('/turtlebotEKF/map', map_msg(genpy.Time.from_sec(stamp), 'map',
                                                self.runner.ekf.map_entries()), t)
        self.map_written, self.map_due = (stamp, n), None

    def finish(self):
        """The map of the last applied frame, if it was not written yet."""
        if self.out and self.map_due is not None:
            self.map_at(self.map_due[0], self.map_due[1], final=True)

    def result(self):
        ekf = self.runner.ekf
        covs = np.array(self.covs).reshape(-1, 3, 3) if self.covs else np.array([])
        return {'t': np.array(self.ts), 'pose': np.array(self.poses), 'cov': covs,
                'landmarks': ekf.landmarks(), 'counters': dict(ekf.counters())}

    def smooth(self, res, key_spacing):
        """Smooth the run; its poses at the EKF's pose times into ``res`` and the bag."""
        run = self.runner.ekf.smooth(key_spacing)
        sp, sc = run.poses_at(self.ekf_t)
        res.update(smoothed=run, smoothed_pose=sp, smoothed_cov=sc)
        zero = (np.zeros(3), np.zeros((3, 3)))
        for st, p, c in zip(self.stamps, sp, sc):
            self.write('/turtlebotEKF/pose_smoothed', pose_msg(st, 'map', 'base_link', p, c, *zero),
                       st)
        last = self.stamps[-1]
        self.write('/turtlebotEKF/map_smoothed', smoothed_map_msg(last, 'map', run), last)


def read_topic(path, topic):
    """The messages of ``topic`` in the bag ``path``, deserialized, in time order."""
    bag = _read_bag(path)
    if bag is None:
        import rosbag
        with rosbag.Bag(path) as b:
            return [m for _, m, _ in b.read_messages([topic])]
    out = []
    for conn, data, _, _ in bag_format.read_records(bag, set([topic])):
        msg = message_class(conn)()
        msg.deserialize(data)
        out.append(msg)
    return out


def bag_topics(path):
    """The topics of the bag ``path`` (with at least one message)."""
    bag = _read_bag(path)
    if bag is not None:
        return sorted(set(c.topic for c in bag[1]))
    import rosbag
    with rosbag.Bag(path) as b:
        return sorted(b.get_type_and_topic_info().topics)


def run_bag(in_bag, out_bag=None, progress=None, odom_topic='/odom',
            markers_topic='/ar_detector/ar_markers', truth_topics=None,
            smooth=False, smoother_key_spacing=1.0, map_period=0.5, writer=None,
            **runner_args):
    """Run the pipeline on ``in_bag``; write the outputs to ``out_bag`` when given.

    ``truth_topics``: the input topics copied to the output (default: every
    ``/ground_truth/*`` topic of the bag); ``map_period``: s of stamps between two map
    messages of an unchanged landmark set (the module docstring); ``writer``: a callable
    opening the output bag for writing (default :class:`bag_format.BagWriter`, which writes
    what ``rosbag.Bag(path, 'w')`` would).

    ``runner_args`` go to :class:`pipeline_runner.PipelineRunner` (seed, ekf_params,
    noise_params, correction, calibration_file, accepted_ids, max_range, mount_args, noise).

    Returns
    -------
    dict
        ``t`` (K,), ``pose`` (K, 3), ``cov`` (K, 3, 3) of the estimate after each odometry
        message (``t``: the stamps the poses carry, see the module docstring),
        ``landmarks`` (the final ``EkfSlamPipeline.landmarks()``), ``counters``; with
        ``smooth``: ``smoothed``, the :class:`smoother.SmoothedRun`, and ``smoothed_pose``,
        ``smoothed_cov`` at ``t``.
    """
    runner = PipelineRunner(history=smooth, **runner_args)
    if truth_topics is None:
        truth_topics = [k for k in bag_topics(in_bag) if k.startswith(TRUTH_PREFIX)]
    truth_topics = set(truth_topics)
    items = _input_messages(in_bag, odom_topic, markers_topic, truth_topics)
    _LAST_BAG.clear()
    out = (writer or bag_format.BagWriter)(out_bag) if out_bag else None
    replay = _Replay(runner, out, odom_topic, map_period)
    try:
        for k, (stamp, _, _, topic, msg) in enumerate(items):
            if progress is not None and k % 500 == 0:
                progress(k / float(max(1, len(items))))
            if topic in truth_topics:
                replay.write(topic, msg, genpy.Time.from_sec(stamp))
            elif topic == odom_topic:
                replay.odom(stamp, msg)
            else:
                replay.frame(stamp, msg)
        replay.finish()
        res = replay.result()
        if smooth and len(replay.ts):
            replay.smooth(res, smoother_key_spacing)
    finally:
        if out:
            out.close()
    if progress is not None:
        progress(1.0)
    return res
