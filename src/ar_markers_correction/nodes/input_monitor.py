"""Input health of a node on ``/diagnostics``, with ``diagnostic_updater`` (imports rospy).

:class:`InputMonitor` holds one :class:`core.input_health.InputHealth` per subscription and
publishes, once per period, through a ``diagnostic_updater.Updater`` (statuses named
``<node>: <topic> input``, ``<topic> rate``, ``<topic> stamps``):

* the input's own status: ERROR when every message of the period was refused, WARN when some
  were, when header sequence numbers were skipped (a subscriber queue overflowed, the
  transport lost messages) or when the rate was below the expected one; with its counters;
* ``diagnostic_updater.FrequencyStatus`` of the input when an expected rate is set;
* ``diagnostic_updater.TimeStampStatus`` of its stamps' delay behind the clock (ERROR when a
  stamp is ahead by more than ``max_clock_lead`` or behind by more than ``max_stamp_delay``).

A node calls :meth:`InputMonitor.receive` first in its callback (True: refuse the message,
its stamp is too far ahead of the wall clock) and then :meth:`InputMonitor.use` or
:meth:`InputMonitor.refuse`. Under ``/use_sim_time`` the stamps are not refused against the
clock (only reported): a node's view of ``/clock`` lags behind the messages when the node is
busy (a bag replayed at 5x on a loaded machine: 1,829 of 7,083 odometry messages were ahead
of the EKF's clock by more than 5 s), and the core's own checks against the newest accepted
stamps (:mod:`core.plausibility`) hold there.
"""
import diagnostic_updater
import rospy

from ar_markers_correction.core.input_health import InputHealth


def publisher_of(msg):
    """The ``callerid`` of a received message ('' when rospy did not attach it)."""
    return (getattr(msg, '_connection_header', None) or {}).get('callerid', '')


class InputMonitor(object):
    """``/diagnostics`` of a node's inputs (module docstring).

    Parameters
    ----------
    inputs : sequence of (str, float)
        ``(topic, expected rate (Hz, 0 = not checked))`` of each input.
    max_clock_lead : float
        s, ``~max_clock_lead``.
    max_stamp_delay : float
        s, ``~max_stamp_delay``: a larger delay of a stamp behind the clock is an ERROR of
        its stamps status (only reported: late messages are the filter's business).
    period : float
        s between two reports.
    """

    def __init__(self, inputs, max_clock_lead, max_stamp_delay, period=1.0):
        self.health, self.ticks = {}, {}
        self.updater = diagnostic_updater.Updater()
        self.updater.setHardwareID(rospy.get_name())
        for topic, rate in inputs:
            h = InputHealth(topic, rate, max_clock_lead)
            self.health[topic] = h
            self.updater.add('%s input' % topic, lambda stat, h=h: self._run(h, stat))
            tasks = [diagnostic_updater.TimeStampStatus(diagnostic_updater.TimeStampStatusParam(
                -float(max_clock_lead), float(max_stamp_delay)), '%s stamps' % topic)]
            if rate > 0:
                tasks.append(diagnostic_updater.FrequencyStatus(
                    diagnostic_updater.FrequencyStatusParam({'min': float(rate)}, 0.1, 5),
                    '%s rate' % topic))
            for task in tasks:
                self.updater.add(task)
            self.ticks[topic] = tasks
        self.period = self.seconds = float(period)
        self.last = rospy.get_time()
        self.timer = rospy.Timer(rospy.Duration(self.period), lambda _: self._update(),
                                 reset=True)

    def receive(self, topic, msg, stamp, seq=0):
        """Count one message of ``topic`` (``stamp``: a rospy.Time); True when it must be
        refused (stamp too far ahead of the running clock; counted)."""
        tasks = self.ticks[topic]
        tasks[0].tick(stamp)
        for task in tasks[1:]:
            task.tick()
        now = rospy.get_time() if rospy.rostime.is_wallclock() else 0.0
        return self.health[topic].receive(stamp.to_sec(), int(seq or 0), publisher_of(msg),
                                          now) is not None

    def use(self, topic):
        self.health[topic].use()

    def resubscribed(self, topic):
        """``topic``'s subscription was made anew (see InputHealth.resubscribed)."""
        self.health[topic].resubscribed()

    def refuse(self, topic, reason):
        self.health[topic].refuse(str(reason))

    def _update(self):
        now = rospy.get_time()
        self.seconds = now - self.last if now > self.last else self.period
        self.last = now
        self.updater.force_update()

    def _run(self, health, stat):
        level, message, values = health.report(self.seconds)
        stat.summary(level, message)
        for key, value in values:
            stat.add(key, str(value))
        return stat
