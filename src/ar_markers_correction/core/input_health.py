"""What one input topic of a node received and what became of it (ROS-free counting).

A node keeps one :class:`InputHealth` per subscription and tells it, for every message, what
it received (stamp, header sequence number, publisher) and whether the message was used or
refused (and why). Once per diagnostics period :meth:`InputHealth.report` sums the period
up as a ``/diagnostics`` level and message:

* **ERROR** when messages came and every one of them was refused (the reasons are named):
  the node is running but useless on this input;
* **WARN** when some were refused, when sequence numbers were skipped (messages lost between
  the publisher and this callback: a subscriber queue overflowed or the transport dropped
  them; counted per publisher, a sequence going backwards is a restart, not a loss), or when
  the rate was below ``expected_rate`` (Hz; 0 = not checked; such periods are counted);
* OK otherwise.

Refused before anything else (:meth:`InputHealth.receive`): a stamp more than
``max_clock_lead`` seconds ahead of the clock, when a clock is running (``now`` > 0).
"""
import threading
from collections import OrderedDict

#: /diagnostics levels (diagnostic_msgs/DiagnosticStatus).
OK, WARN, ERROR = 0, 1, 2
#: The reason :meth:`InputHealth.receive` refuses a message with.
FUTURE_OF_CLOCK = 'future_of_clock'


class InputHealth(object):
    """Counters of one input (see the module docstring).

    Parameters
    ----------
    topic : str
        The input's name, as /diagnostics shows it.
    expected_rate : float
        Hz, the slowest acceptable rate (0 = not checked).
    max_clock_lead : float
        s, a stamp further ahead of the running clock is refused.
    """

    def __init__(self, topic, expected_rate=0.0, max_clock_lead=5.0):
        self.topic = topic
        self.expected_rate = float(expected_rate)
        self.max_clock_lead = float(max_clock_lead)
        self.lock = threading.Lock()
        self.received = self.used_count = self.lost = self.slow_periods = 0
        self.refused = OrderedDict()          # reason -> count since the start
        self._seq = {}                        # publisher -> last sequence number
        self._window = self._new_window()

    @staticmethod
    def _new_window():
        return {'received': 0, 'used': 0, 'lost': 0, 'refused': OrderedDict()}

    def receive(self, stamp, seq=0, publisher='', now=0.0):
        """Count one message stamped ``stamp`` (s) with header sequence number ``seq`` (0 =
        unknown) from ``publisher`` when the clock reads ``now`` (s; 0 = no clock).
        Returns :data:`FUTURE_OF_CLOCK` (counted as refused) or None."""
        with self.lock:
            self.received += 1
            self._window['received'] += 1
            if seq:
                last = self._seq.get(publisher)
                if last is not None and seq > last + 1:
                    self.lost += seq - last - 1
                    self._window['lost'] += seq - last - 1
                self._seq[publisher] = seq
        if now > 0.0 and stamp - now > self.max_clock_lead:
            self.refuse(FUTURE_OF_CLOCK)
            return FUTURE_OF_CLOCK
        return None

    def resubscribed(self):
        """The subscription was made anew (a lazy node): the messages published while it was
        off are not lost, the next sequence numbers start afresh."""
        with self.lock:
            self._seq.clear()

    def use(self):
        """The last message received was used."""
        with self.lock:
            self.used_count += 1
            self._window['used'] += 1

    def refuse(self, reason):
        """The last message received was refused for ``reason`` (a short name)."""
        with self.lock:
            for counts in (self.refused, self._window['refused']):
                counts[reason] = counts.get(reason, 0) + 1

    def report(self, seconds):
        """``(level, message, values)`` of the period of ``seconds`` s since the last report
        (``values``: ordered ``(name, number)`` pairs, totals since the start); starts a new
        period."""
        with self.lock:
            w, self._window = self._window, self._new_window()
            rate = w['received'] / seconds if seconds > 0 else 0.0
            slow = 0.0 < self.expected_rate and rate < self.expected_rate
            self.slow_periods += int(slow)
            values = [('received', self.received), ('used', self.used_count),
                      ('lost (sequence gaps)', self.lost), ('rate (Hz)', round(rate, 2)),
                      ('periods below %g Hz' % self.expected_rate, self.slow_periods)]
            values += [('refused ' + k, n) for k, n in self.refused.items()]
        reasons = ', '.join('%s %d' % kv for kv in w['refused'].items())
        if w['received'] and not w['used'] and w['refused']:
            return ERROR, '%s: refusing every message (%s)' % (self.topic, reasons), values
        notes = []
        if w['refused']:
            notes.append('refused %d of %d (%s)' % (sum(w['refused'].values()), w['received'],
                                                    reasons))
        if w['lost']:
            notes.append('%d lost (sequence gaps)' % w['lost'])
        if slow:
            notes.append('rate %.1f Hz below %g Hz' % (rate, self.expected_rate))
        if notes:
            return WARN, '%s: %s' % (self.topic, '; '.join(notes)), values
        return OK, '%s: ok' % self.topic, values
