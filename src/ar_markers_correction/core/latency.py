"""Latency of a node's outputs behind their inputs' stamps, over the last N messages (ROS-free).

A node keeps one :class:`LatencyStats` with a :class:`LatencyWindow` per *stage* (a path from
an input's stamp to an output, e.g. "detection stamp → pose") and adds, whenever it publishes
an output, the delay ``clock - stamp`` (s) of each input that output used. Once per
diagnostics period :meth:`LatencyStats.report` sums the windows up as ``/diagnostics`` values:
per stage its count (in the window), p50, p99 and max (ms), and the total since the start.

The percentiles are those of ``numpy.percentile`` with its default (linear) interpolation:
the q-th percentile of the n sorted delays ``d`` is ``d[k] + f (d[k+1] - d[k])`` with
``k + f = q / 100 (n - 1)``.

The clock is the caller's: with wall time it is the true delay; under ``/use_sim_time`` it
is the delay on the node's ``/clock`` (bag time: the wall delay times the play rate, to the
clock's publication period; a stamp newer than the node's clock gives a negative delay).
"""
import math
import threading
from collections import OrderedDict

#: /diagnostics level of a latency report (diagnostic_msgs/DiagnosticStatus.OK).
OK = 0


def percentile(sorted_values, q):
    """The ``q``-th percentile (0 ≤ q ≤ 100) of ``sorted_values`` (ascending, non-empty),
    linearly interpolated as ``numpy.percentile``'s default."""
    n = len(sorted_values)
    position = (n - 1) * float(q) / 100.0
    k = int(math.floor(position))
    if k >= n - 1:
        return float(sorted_values[-1])
    f = position - k
    return float(sorted_values[k]) + f * (float(sorted_values[k + 1]) - float(sorted_values[k]))


class LatencyWindow(object):
    """The last ``size`` delays (s) of one stage: a ring buffer.

    Parameters
    ----------
    size : int
        Delays kept (≥ 1); an older one is overwritten by each new one.
    """

    def __init__(self, size):
        size = int(size)
        if size < 1:
            raise ValueError('latency window of %r messages: expected at least 1' % (size,))
        self.size = size
        self._values = [0.0] * size
        self._next = 0
        self.count = 0          # delays in the window (≤ size)
        self.total = 0          # delays added since the start

    def add(self, delay):
        """Record one delay (s); a non-finite one is ignored (returns False)."""
        delay = float(delay)
        if not math.isfinite(delay):
            return False
        self._values[self._next] = delay
        self._next = (self._next + 1) % self.size
        self.count = min(self.count + 1, self.size)
        self.total += 1
        return True

    def values(self):
        """The delays in the window, oldest first (a list)."""
        if self.count < self.size:
            return self._values[:self.count]
        return self._values[self._next:] + self._values[:self._next]

    def summary(self):
        """``{'count', 'p50', 'p99', 'max'}`` of the window (s; None without delays)."""
        ordered = sorted(self.values())
        if not ordered:
            return {'count': 0, 'p50': None, 'p99': None, 'max': None}
        return {'count': len(ordered), 'p50': percentile(ordered, 50),
                'p99': percentile(ordered, 99), 'max': ordered[-1]}


class LatencyStats(object):
    """The latency windows of a node's stages and their ``/diagnostics`` report.

    Parameters
    ----------
    stages : sequence of str
        Names of the stages, in report order (the first is the headline of the message).
    size : int
        Delays kept per stage (the node's ``~latency_window``).
    clock : str
        What the delays are measured with, reported as is (e.g. 'wall', 'sim (/clock)').
    """

    def __init__(self, stages, size, clock='wall'):
        self.windows = OrderedDict((str(s), LatencyWindow(size)) for s in stages)
        if not self.windows:
            raise ValueError('a latency report needs at least one stage')
        self.size = int(size)
        self.clock = str(clock)
        self.lock = threading.Lock()

    def add(self, stage, delay):
        """One delay (s) of ``stage`` (one of the names given)."""
        with self.lock:
            return self.windows[stage].add(delay)

    def summary(self, stage):
        """:meth:`LatencyWindow.summary` of ``stage``."""
        with self.lock:
            return self.windows[stage].summary()

    def report(self):
        """``(level, message, values)``: always OK (the figures are information, not a fault);
        the message gives the first stage's p50 / p99; ``values`` ordered ``(name, text)``
        pairs, milliseconds rounded to 0.01 (``-`` before any message)."""
        values = [('clock', self.clock), ('window (messages)', self.size)]
        head = None
        for stage, window in self.windows.items():
            with self.lock:
                s, total = window.summary(), window.total
            values += [('%s count' % stage, s['count']), ('%s total' % stage, total)]
            values += [('%s %s (ms)' % (stage, k), _ms(s[k])) for k in ('p50', 'p99', 'max')]
            if head is None:
                head = (stage, s)
        stage, s = head
        if not s['count']:
            return OK, '%s: no message yet' % stage, values
        return OK, '%s: p50 %s ms, p99 %s ms (last %d)' % (
            stage, _ms(s['p50']), _ms(s['p99']), s['count']), values


def _ms(seconds):
    return '-' if seconds is None else '%.2f' % (1000.0 * seconds)


class AwaitingOutput(object):
    """Stamps of inputs a filter has used whose output has not been published yet.

    The EKF applies a marker frame in one callback and publishes the pose that includes it
    with the next odometry: :meth:`used` notes the frame's stamp, :meth:`published` adds
    ``now - stamp`` of every noted stamp to ``stage`` of ``stats`` and forgets them. At most
    ``limit`` stamps wait (the oldest are forgotten: no output, no delay to measure).
    """

    def __init__(self, stats, stage, limit):
        self.stats = stats
        self.stage = stage
        self.limit = max(1, int(limit))
        self.stamps = []

    def used(self, stamp):
        """An input stamped ``stamp`` (s) went into the state the next output shows."""
        self.stamps.append(float(stamp))
        del self.stamps[:-self.limit]

    def published(self, now):
        """The output went out at ``now`` (s, the clock of the stamps); returns the delays."""
        delays = [now - t for t in self.stamps]
        self.stamps = []
        for d in delays:
            self.stats.add(self.stage, d)
        return delays
