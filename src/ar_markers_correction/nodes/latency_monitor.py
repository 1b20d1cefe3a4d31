"""A node's output latency on ``/diagnostics``, with ``diagnostic_updater`` (imports rospy).

:class:`LatencyMonitor` holds a :class:`core.latency.LatencyStats` and adds it as the task
``latency`` (status ``<node>: latency``) to a ``diagnostic_updater.Updater``: the node's
:class:`input_monitor.InputMonitor`'s when it has one, else its own, updated once per period.
The node calls :meth:`LatencyMonitor.since` with an input's stamp when it publishes the
output made from it. The delay is ``rospy.get_time() - stamp``: the wall clock on a robot;
under ``/use_sim_time`` the node's ``/clock`` (the status says which, ``clock``), so that
with ``rosbag play --clock`` it is the delay in bag time, to the resolution of the clock's
publication (``rosbag play``: 100 Hz), and may be negative when the node's clock lags behind
the messages.
"""
import diagnostic_updater
import rospy

from ar_markers_correction.core.latency import AwaitingOutput, LatencyStats


class LatencyMonitor(object):
    """The latency status of a node (module docstring).

    Parameters
    ----------
    stages : sequence of str
        Names of the measured paths (input stamp → output), the headline first.
    size : int
        Messages per statistic (``~latency_window``).
    updater : diagnostic_updater.Updater, optional
        The node's; None: one of its own, updated every ``period`` s.
    """

    def __init__(self, stages, size, updater=None, period=1.0):
        clock = 'wall' if rospy.rostime.is_wallclock() else 'sim (/clock)'
        self.stats = LatencyStats(stages, size, clock)
        self.timer = None
        if updater is None:
            updater = diagnostic_updater.Updater()
            updater.setHardwareID(rospy.get_name())
            self.timer = rospy.Timer(rospy.Duration(float(period)),
                                     lambda _: updater.force_update(), reset=True)
        self.updater = updater
        updater.add('latency', self._run)

    def since(self, stage, stamp):
        """The output of ``stage`` made from the input stamped ``stamp`` (rospy.Time) goes
        out now."""
        self.stats.add(stage, rospy.get_time() - stamp.to_sec())

    def awaiting(self, stage, limit):
        """A :class:`core.latency.AwaitingOutput` of ``stage`` (inputs used now, published
        later): its ``published`` takes ``rospy.get_time()``."""
        return AwaitingOutput(self.stats, stage, limit)

    def _run(self, stat):
        level, message, values = self.stats.report()
        stat.summary(level, message)
        for key, value in values:
            stat.add(key, str(value))
        return stat
