"""Helpers shared by the ROS wrappers (imports rospy): parameters, counters, stamps."""
import rospy


def get_params(defaults, namespace='~'):
    """Read every key of ``defaults`` from the parameter server (private names by default).

    Returns a dict of the same keys, each the parameter's value or the default; the type of a
    value that comes from the server is checked against the default's (int accepted for
    float) and a clear error is raised for a mismatch.
    """
    out = {}
    for key, default in defaults.items():
        value = rospy.get_param(namespace + key, default)
        if default is not None and not _same_kind(value, default):
            raise ValueError('parameter %s%s = %r: expected a %s like the default %r'
                             % (namespace, key, value, type(default).__name__, default))
        out[key] = value
    return out


def _same_kind(value, default):
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, (int, float)):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, (list, tuple)):
        return isinstance(value, (list, tuple))
    if isinstance(default, str):
        return isinstance(value, str)
    return True


class DropCounter(object):
    """Counts dropped or rejected inputs by reason and logs each reason throttled.

    ``count(reason, message)`` increments the counter and emits a ``logwarn`` at most once
    every ``period`` seconds per reason, with the running total in the line.
    """

    def __init__(self, name, period=5.0):
        self.name = name
        self.period = period
        self.counts = {}
        self._last = {}

    def count(self, reason, message, level='warn'):
        n = self.counts.get(reason, 0) + 1
        self.counts[reason] = n
        now = rospy.get_time()
        last = self._last.get(reason)
        if last is None or now - last >= self.period or now < last:
            self._last[reason] = now
            log = rospy.logwarn if level == 'warn' else rospy.loginfo
            log('%s: %s (%s: %d so far)', self.name, message, reason, n)

    def summary(self):
        return ', '.join('%s=%d' % kv for kv in sorted(self.counts.items())) or 'nothing dropped'


class Diagnostics(object):
    """Publishes a node's counters on ``/diagnostics`` (diagnostic_msgs) once per ``period``.

    ``collect()`` returns an ordered mapping ``{name: number}`` (everything the node counts);
    ``drops`` is the node's :class:`DropCounter`. The status is OK, or WARN with the reasons
    when something was dropped during the last period: rqt_robot_monitor and the
    diagnostic aggregator show what a node threw away and why, while it keeps running.
    ``warning``, optional, returns '' or a text that makes the status WARN while it lasts
    (a state rather than a drop: "not localized: ...").
    """

    def __init__(self, name, collect, drops, period=1.0, warning=None):
        from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401 (fail early if absent)
        self.name = name
        self.collect = collect
        self.drops = drops
        self.warning = warning
        self.last = {}
        self.pub = rospy.Publisher('/diagnostics', DiagnosticArray, queue_size=2)
        # reset=True: survives /clock moving backwards (a bag played in a loop)
        self.timer = rospy.Timer(rospy.Duration(period), lambda _: self.publish(), reset=True)

    def publish(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        status = DiagnosticStatus()
        status.name = '%s: counters' % self.name
        status.hardware_id = rospy.get_name()
        recent = sorted(k for k, n in self.drops.counts.items() if n > self.last.get(k, 0))
        self.last = dict(self.drops.counts)
        texts = [self.warning()] if self.warning is not None else []
        if recent:
            texts.append('dropped: %s' % ', '.join(recent))
        texts = [t for t in texts if t]
        if texts:
            status.level = DiagnosticStatus.WARN
            status.message = '; '.join(texts)
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'ok'
        values = list(self.collect().items()) + [
            ('dropped ' + k, n) for k, n in sorted(self.drops.counts.items())]
        status.values = [KeyValue(str(k), str(v)) for k, v in values]
        arr = DiagnosticArray()
        arr.header.stamp = rospy.Time.now()
        arr.status = [status]
        self.pub.publish(arr)
