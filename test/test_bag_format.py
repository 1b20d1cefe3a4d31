"""``tools.bag_format``: the bag writer writes rosbag's bytes, the reader reads rosbag's order.

* the same seeded sequence of writes (several topics and message types, message objects and
  raw records, bag times going backwards and repeating, small and default chunk thresholds,
  an empty bag) through ``rosbag.Bag(path, 'w')`` and :class:`bag_format.BagWriter`: the two
  files are equal byte for byte, and rosbag reads the writer's back message by message;
* :func:`bag_format.read_records` of a bag rosbag wrote (times out of order across chunks,
  several connections) yields what ``rosbag.Bag.read_messages(topics, raw=True)`` yields, in
  the same order (topic, bytes, time);
* what it cannot read (a compressed bag, an unclosed one) is left to rosbag (None);
* ``tools.offline``'s Odometry fields read from the bytes equal genpy's ``deserialize``.

Skipped when rosbag or the message packages are not available (the Python 3.8 venv).
"""
import io
import math

import numpy as np
import pytest

rosbag = pytest.importorskip('rosbag')
nav_msgs = pytest.importorskip('nav_msgs.msg')
std_msgs = pytest.importorskip('std_msgs.msg')
genpy = pytest.importorskip('genpy')

from ar_markers_correction.tools import bag_format, offline  # noqa: E402


def serialized(msg):
    buf = io.BytesIO()
    msg.serialize(buf)
    return buf.getvalue()


def odometry(rng, k):
    m = nav_msgs.Odometry()
    m.header.seq = k
    m.header.stamp = genpy.Time(int(rng.integers(0, 2 ** 31)), int(rng.integers(0, 10 ** 9)))
    m.header.frame_id = 'odom' if k % 3 else 'ödöm/%d' % k
    m.child_frame_id = 'base_link' * (1 + k % 2)
    p = m.pose.pose
    p.position.x, p.position.y, p.position.z = rng.normal(size=3).tolist()
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q.tolist()
    m.pose.covariance = rng.normal(size=36).tolist()
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = \
        rng.normal(size=3).tolist()
    m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z = \
        rng.normal(size=3).tolist()
    m.twist.covariance = rng.normal(size=36).tolist()
    return m


def writes(seed, n=400):
    """A seeded sequence of ``(topic, msg, time, raw)`` writes."""
    rng = np.random.default_rng(seed)
    out, t = [], 100.0
    for k in range(n):
        t += float(rng.choice([0.02, 0.0, -0.3, 0.01]))          # back, repeated, forward
        stamp = genpy.Time.from_sec(max(t, 0.0))
        kind = k % 4
        if kind == 0:
            out.append(('/odom', odometry(rng, k), stamp, False))
        elif kind == 1:
            m = odometry(rng, k)
            out.append(('/raw_odom', ('nav_msgs/Odometry', serialized(m), m._md5sum,
                                      nav_msgs.Odometry), stamp, True))
        elif kind == 2:
            out.append(('/text', std_msgs.String(data='x' * int(rng.integers(0, 3000))), stamp,
                        False))
        else:
            out.append(('/count', std_msgs.Int32(data=int(rng.integers(-9, 9))), stamp, False))
    return out


def write_all(bag, items):
    for topic, msg, t, raw in items:
        bag.write(topic, msg, t, raw=raw)
    bag.close()


@pytest.mark.parametrize('threshold', [1500, bag_format.CHUNK_THRESHOLD])
def test_the_writer_writes_rosbags_bytes(tmp_path, threshold):
    items = writes(3)
    ref, got = str(tmp_path / 'ref.bag'), str(tmp_path / 'got.bag')
    write_all(rosbag.Bag(ref, 'w', chunk_threshold=threshold), items)
    write_all(bag_format.BagWriter(got, chunk_threshold=threshold), items)
    with open(ref, 'rb') as a, open(got, 'rb') as b:
        assert a.read() == b.read()
    with rosbag.Bag(got) as bag:
        assert bag.get_message_count() == len(items)
        if threshold == 1500:
            assert len(bag._chunks) > 20
        back = [(topic, rec[1], t) for topic, rec, t in bag.read_messages(raw=True)]
    expected = sorted(((topic, msg[1] if raw else serialized(msg), t)
                       for topic, msg, t, raw in items), key=lambda e: e[2])
    assert sorted(back, key=lambda e: (e[2], e[0], e[1])) == \
        sorted(expected, key=lambda e: (e[2], e[0], e[1]))


def test_an_empty_bag_is_rosbags(tmp_path):
    ref, got = str(tmp_path / 'ref.bag'), str(tmp_path / 'got.bag')
    rosbag.Bag(ref, 'w').close()
    bag_format.BagWriter(got).close()
    with open(ref, 'rb') as a, open(got, 'rb') as b:
        assert a.read() == b.read()


def test_the_reader_reads_in_rosbags_order(tmp_path):
    path = str(tmp_path / 'in.bag')
    items = writes(5, n=600)
    write_all(rosbag.Bag(path, 'w', chunk_threshold=4000), items)
    bag = bag_format.read_bag(path)
    assert bag is not None
    for topics in (['/odom', '/raw_odom', '/text', '/count'], ['/count', '/odom'], ['/text']):
        with rosbag.Bag(path) as b:
            ref = [(topic, rec[1], t.secs, t.nsecs)
                   for topic, rec, t in b.read_messages(topics, raw=True)]
        got = [(c.topic, data, s, ns) for c, data, s, ns in
               bag_format.read_records(bag, set(topics))]
        assert got == ref and len(got) > 100
    conns = dict((c.topic, c) for c in bag[1])
    assert conns['/odom'].type == 'nav_msgs/Odometry'
    assert conns['/odom'].md5sum == nav_msgs.Odometry._md5sum
    assert conns['/text'].definition == std_msgs.String._full_text


def test_what_the_reader_cannot_read_is_left_to_rosbag(tmp_path):
    items = writes(6, n=40)
    packed = str(tmp_path / 'bz2.bag')
    write_all(rosbag.Bag(packed, 'w', compression='bz2'), items)
    assert bag_format.read_bag(packed) is None
    open_bag = str(tmp_path / 'open.bag')
    w = bag_format.BagWriter(open_bag)
    for topic, msg, t, raw in items:
        w.write(topic, msg, t, raw=raw)
    w._close_chunk()
    w._file.flush()                          # written, never closed: no index
    assert bag_format.read_bag(open_bag) is None
    w.close()
    assert bag_format.read_bag(open_bag) is not None
    other = str(tmp_path / 'text.bag')
    with open(other, 'wb') as f:
        f.write(b'not a bag')
    assert bag_format.read_bag(other) is None


def test_odometry_fields_from_the_bytes_are_genpys():
    rng = np.random.default_rng(12)
    for k in range(60):
        m = odometry(rng, k)
        data = serialized(m)
        back = nav_msgs.Odometry()
        back.deserialize(data)
        got = offline._odometry_fields(data, 'raw')
        ref = offline.OdomInput.of_message(back, 'raw')
        assert (got.stamp.secs, got.stamp.nsecs) == (ref.stamp.secs, ref.stamp.nsecs)
        assert (got.v, got.w) == (ref.v, ref.w)
        assert (got.v, got.w) == (m.twist.twist.linear.x, m.twist.twist.angular.z)
        assert got.pose == ref.pose and math.isfinite(got.pose[2])
