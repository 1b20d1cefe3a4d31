"""The rosbag 2.0 file format written and read without ``rosbag``'s per-message machinery.

:class:`BagWriter` writes what ``rosbag.Bag(path, 'w')`` writes, byte for byte (uncompressed
chunks of at least ``chunk_threshold`` bytes, a connection record in the chunk where a topic
first appears, each chunk followed by its index records — entries of a connection in stamp
order, equal stamps in the order written —, the connection and chunk-info records at the end
and the file header rewritten with their position). It keeps the chunk in memory and each
record's header as prepacked bytes, where ``rosbag.Bag.write`` builds a header dict, seeks
and tells per message and keeps every index sorted by inserting each entry with genpy's
several-call time comparison.

:func:`read_records` reads the messages of an indexed, uncompressed, unencrypted bag (what
``rosbag record`` and :class:`BagWriter` write) in the order ``rosbag.Bag.read_messages``
yields them (the index entries of the chosen connections merged by time; at equal times the
earlier connection first), as raw bytes; :func:`readable` tells whether a bag is of that
kind (else the caller uses ``rosbag``).

The format: http://wiki.ros.org/Bags/Format/2.0.
"""
import heapq
import struct

VERSION_LINE = b'#ROSBAG V2.0\n'
#: The file header record is padded to this size (rosbag's ``_FILE_HEADER_LENGTH``).
FILE_HEADER_LENGTH = 4096
#: rosbag's default ``chunk_threshold`` (bytes).
CHUNK_THRESHOLD = 768 * 1024
OP_MSG_DATA, OP_FILE_HEADER, OP_INDEX_DATA, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = (
    2, 3, 4, 5, 6, 7)

_U32 = struct.Struct('<L')
_TIME_LEN = struct.Struct('<LLL')       # secs, nsecs, then a uint32 (offset or data length)
_PAIR = struct.Struct('<LL')


def _field(name, value):
    """One header field ``name=value`` with its length prefix."""
    if not isinstance(value, bytes):
        value = value.encode()
    body = name.encode() + b'=' + value
    return _U32.pack(len(body)) + body


def _header(fields):
    """A record header (sized) of ``[(name, value)]`` in that order, as rosbag writes it."""
    body = b''.join(_field(k, v) for k, v in fields)
    return _U32.pack(len(body)) + body


def _sized(data):
    return _U32.pack(len(data)) + data


def _op(op):
    return struct.pack('<B', op)


def connection_header(topic, msg_type, md5sum, definition):
    """The connection header rosbag writes for a topic (its field order)."""
    return (('topic', topic), ('type', msg_type), ('md5sum', md5sum),
            ('message_definition', definition))


class _Connection(object):
    """A topic's connection: its header; ``id`` and the prepacked start of its message
    records once its first message is written (rosbag numbers connections in that order)."""

    __slots__ = ('id', 'topic', 'header', 'prefix')

    def __init__(self, topic, header):
        self.id, self.topic, self.header, self.prefix = None, topic, header, None

    def number(self, cid):
        self.id = cid
        # a message record's header up to its time: op, conn (rosbag's field order)
        fields = _field('op', _op(OP_MSG_DATA)) + _field('conn', _U32.pack(cid))
        self.prefix = _U32.pack(len(fields) + 4 + 13) + fields + _U32.pack(13) + b'time='

    def record(self):
        """The connection record (op, topic, conn; then the connection header)."""
        return (_header((('op', _op(OP_CONNECTION)), ('topic', self.topic),
                         ('conn', _U32.pack(self.id)))) + _header(self.header))


class BagWriter(object):
    """A bag written as ``rosbag.Bag(path, 'w')`` writes it (module docstring).

    Parameters
    ----------
    path : str
        The output file (truncated).
    chunk_threshold : int
        A chunk is closed once its data exceed this many bytes (rosbag's default).
    """

    def __init__(self, path, chunk_threshold=CHUNK_THRESHOLD):
        self._file = open(path, 'w+b')
        self.chunk_threshold = int(chunk_threshold)
        self._file.write(VERSION_LINE)
        self._header_pos = self._file.tell()
        self._write_file_header(0, 0, 0)
        self._connections = {}           # topic -> _Connection
        self._numbered = []              # the connections written, by id
        self._chunks = []                # (pos, start ns, end ns, start, end, {conn: count})
        self._chunk = None               # the open chunk's data: a list of bytes
        self._size = 0                   # ... its length

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def connection(self, topic, msg_type, md5sum, definition):
        """The connection of ``topic`` (made, with this header, at its first message)."""
        conn = self._connections.get(topic)
        if conn is None:
            conn = _Connection(topic, connection_header(topic, msg_type, md5sum, definition))
            self._connections[topic] = conn
        return conn

    def write(self, topic, msg, t, raw=False):
        """``rosbag.Bag.write(topic, msg, t, raw)``: ``msg`` a message object or, ``raw``, a
        record ``(type, bytes, md5sum[, position], class)``; ``t`` has ``secs`` and
        ``nsecs``."""
        if raw:
            msg_type, data, md5sum, cls = msg[0], msg[1], msg[2], msg[-1]
            definition = cls._full_text
        else:
            cls = type(msg)
            msg_type, md5sum, definition = cls._type, cls._md5sum, msg._full_text
            data = None
        conn = self._connections.get(topic) or self.connection(topic, msg_type, md5sum,
                                                               definition)
        if data is None:
            buf = _Buffer()
            msg.serialize(buf)
            data = buf.value()
        self.write_data(conn, data, t.secs, t.nsecs)

    def write_data(self, conn, data, secs, nsecs):
        """One message: ``data`` (serialized bytes) on the :meth:`connection` ``conn`` at bag
        time ``secs``, ``nsecs``."""
        ns = secs * 1000000000 + nsecs
        if self._chunk is None:
            self._open_chunk(ns, secs, nsecs)
        if conn.id is None:                   # its first message: the connection record
            conn.number(len(self._numbered))
            self._numbered.append(conn)
            self._append(conn.record())
        index = self._index.get(conn.id)
        if index is None:
            index = self._index[conn.id] = []
        info = self._info
        index.append((ns, secs, nsecs, self._size))
        if ns > info[2]:
            info[2], info[4] = ns, (secs, nsecs)
        elif ns < info[1]:
            info[1], info[3] = ns, (secs, nsecs)
        rec = conn.prefix + _TIME_LEN.pack(secs, nsecs, len(data))
        self._chunk += (rec, data)
        self._size += len(rec) + len(data)
        if self._size > self.chunk_threshold:
            self._close_chunk()

    def _append(self, data):
        self._chunk.append(data)
        self._size += len(data)

    def _open_chunk(self, ns, secs, nsecs):
        # [pos, start ns, end ns, start, end, counts]; counts by connection in order of
        # their first message in the chunk (the index dict's order)
        self._info = [self._file.tell(), ns, ns, (secs, nsecs), (secs, nsecs)]
        self._chunk, self._size, self._index = [], 0, {}

    def _close_chunk(self):
        data = b''.join(self._chunk)
        head = _header((('op', _op(OP_CHUNK)), ('compression', 'none'),
                        ('size', _U32.pack(len(data)))))
        out = [head, _sized(data)]
        counts = []
        for cid, entries in self._index.items():
            entries.sort(key=_first)          # stable: equal stamps in the order written
            body = b''.join(_TIME_LEN.pack(s, n, off) for _, s, n, off in entries)
            out.append(_header((('op', _op(OP_INDEX_DATA)), ('conn', _U32.pack(cid)),
                                ('ver', _U32.pack(1)), ('count', _U32.pack(len(entries))))))
            out.append(_sized(body))
            counts.append((cid, len(entries)))
        self._file.write(b''.join(out))
        pos, _, _, start, end = self._info
        self._chunks.append((pos, start, end, counts))
        self._chunk = None

    def _write_file_header(self, index_pos, n_conn, n_chunks):
        fields = (('op', _op(OP_FILE_HEADER)), ('index_pos', struct.pack('<Q', index_pos)),
                  ('conn_count', _U32.pack(n_conn)), ('chunk_count', _U32.pack(n_chunks)))
        head = _header(fields)
        pad = max(0, FILE_HEADER_LENGTH - (len(head) - 4))
        self._file.write(head + _sized(b' ' * pad))

    def close(self):
        """Write the open chunk, the index and the file header; close the file."""
        if self._file is None:
            return
        if self._chunk is not None:
            self._close_chunk()
        index_pos = self._file.tell()
        out = [c.record() for c in self._numbered]
        for pos, start, end, counts in self._chunks:
            out.append(_header((('op', _op(OP_CHUNK_INFO)), ('ver', _U32.pack(1)),
                                ('chunk_pos', struct.pack('<Q', pos)),
                                ('start_time', _PAIR.pack(*start)),
                                ('end_time', _PAIR.pack(*end)),
                                ('count', _U32.pack(len(counts))))))
            out.append(_sized(b''.join(_PAIR.pack(c, n) for c, n in counts)))
        self._file.write(b''.join(out))
        self._file.seek(self._header_pos)
        self._write_file_header(index_pos, len(self._numbered), len(self._chunks))
        self._file.close()
        self._file = None


def _first(entry):
    return entry[0]


class _Buffer(object):
    """What genpy's ``serialize`` writes to (``write`` only), joined once."""

    __slots__ = ('parts',)

    def __init__(self):
        self.parts = []

    def write(self, data):
        self.parts.append(data)

    def value(self):
        return b''.join(self.parts)


# -- reading -------------------------------------------------------------------------------
def _fields(buf, pos, end):
    """``{name: bytes}`` of the header fields in ``buf[pos:end]``."""
    out = {}
    while pos < end:
        (n,) = _U32.unpack_from(buf, pos)
        body = buf[pos + 4:pos + 4 + n]
        k = body.index(b'=')
        out[body[:k].decode()] = body[k + 1:]
        pos += 4 + n
    return out


def _record(buf, pos):
    """``(header fields, data start, data end, next record)`` of the record at ``pos``."""
    (hlen,) = _U32.unpack_from(buf, pos)
    head = _fields(buf, pos + 4, pos + 4 + hlen)
    pos += 4 + hlen
    (dlen,) = _U32.unpack_from(buf, pos)
    return head, pos + 4, pos + 4 + dlen, pos + 4 + dlen


class Connection(object):
    """A connection of a bag read by :func:`read_bag`: ``id``, ``topic``, ``type``,
    ``md5sum``, ``definition`` (str) and its ``header`` (``{name: bytes}``)."""

    def __init__(self, cid, topic, header):
        self.id, self.topic, self.header = cid, topic, header
        self.type = header['type'].decode()
        self.md5sum = header['md5sum'].decode()
        self.definition = header['message_definition'].decode()


def read_bag(path):
    """The whole bag ``path`` as ``(bytes, [Connection] in the index's order, {conn id:
    [(ns, secs, nsecs, data start, data end)]})``, or None when it is not an indexed,
    uncompressed, unencrypted 2.0 bag (:func:`readable`)."""
    with open(path, 'rb') as f:
        buf = f.read()
    if not buf.startswith(VERSION_LINE):
        return None
    head, _, _, _ = _record(buf, len(VERSION_LINE))
    if 'encryptor' in head or head.get('op') != _op(OP_FILE_HEADER):
        return None
    (index_pos,) = struct.unpack('<Q', head['index_pos'])
    (n_conn,) = _U32.unpack(head['conn_count'])
    (n_chunks,) = _U32.unpack(head['chunk_count'])
    if index_pos == 0:
        return None
    conns, pos = [], index_pos
    for _ in range(n_conn):
        h, a, b, pos = _record(buf, pos)
        conns.append(Connection(_U32.unpack(h['conn'])[0], h['topic'].decode(),
                                _fields(buf, a, b)))
    chunk_pos = []
    for _ in range(n_chunks):
        h, _, _, pos = _record(buf, pos)
        chunk_pos.append(struct.unpack('<Q', h['chunk_pos'])[0])
    entries = dict((c.id, []) for c in conns)
    for cpos in chunk_pos:
        h, a, _, pos = _record(buf, cpos)
        if h.get('compression') != b'none':
            return None
        _chunk_entries(buf, a, pos, entries)
    return buf, [c for c in conns if entries[c.id]], entries


def _chunk_entries(buf, a, pos, entries):
    """The index records after the chunk whose data start at ``a`` (the records starting
    at ``pos``) into ``entries``: each message's time and data span."""
    while pos < len(buf):
        (hlen,) = _U32.unpack_from(buf, pos)
        h = _fields(buf, pos + 4, pos + 4 + hlen)
        if h.get('op') != _op(OP_INDEX_DATA):
            return
        _, ia, ib, pos = _record(buf, pos)
        cid = _U32.unpack(h['conn'])[0]
        out = entries.setdefault(cid, [])
        for k in range(ia, ib, 12):
            secs, nsecs, off = _TIME_LEN.unpack_from(buf, k)
            (mh,) = _U32.unpack_from(buf, a + off)
            ds = a + off + 4 + mh
            (dl,) = _U32.unpack_from(buf, ds)
            out.append((secs * 1000000000 + nsecs, secs, nsecs, ds + 4, ds + 4 + dl))


def read_records(bag, topics):
    """Messages of ``topics`` of a :func:`read_bag` result in ``rosbag.Bag.read_messages``'
    order: ``(Connection, data (bytes), secs, nsecs)``."""
    buf, conns, entries = bag
    chosen = [c for c in conns if c.topic in topics]
    lists = [[(e, c) for e in entries[c.id]] for c in chosen]
    for (ns, secs, nsecs, a, b), c in heapq.merge(*lists, key=_merge_key):
        yield c, buf[a:b], secs, nsecs


def _merge_key(item):
    return item[0][0]
