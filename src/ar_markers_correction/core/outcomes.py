"""What the pipeline did with a message: outcome names and the small result objects.

:class:`Status` is a ``str`` enum, so a status also reads as its text (``Status.OK ==
'ok'``) in logs and in the counters of ``/diagnostics``; code compares the members.
"""
import collections
import enum


class Status(str, enum.Enum):
    """Outcome of one odometry message or one marker frame."""
    OK = 'ok'                  # used
    FIRST = 'first'            # the first odometry (after a start or a reset): the origin
    RESET = 'reset'            # time jumped backwards by more than reset_jump: restarted
    STALE = 'stale'            # older than what was already processed: dropped
    NON_FINITE = 'non_finite'  # NaN or inf in the message: dropped
    QUEUED = 'queued'          # a frame newer than the odometry: waits for it
    TOO_OLD = 'too_old'        # a frame older than the odometry history: dropped
    NO_ODOM = 'no_odom'        # a frame before any odometry: dropped
    IMPLAUSIBLE = 'implausible'  # finite but beyond physical limits (core.plausibility)
    ZERO_STAMP = 'zero_stamp'  # a zero stamp (ROS's "not set") after non-zero ones: dropped
    FUTURE = 'future'          # stamped too far ahead of the newest accepted stamp: dropped

    def __str__(self):
        return self.value

    @property
    def used(self):
        """True for the statuses of a message the filter consumed."""
        return self in (Status.OK, Status.FIRST, Status.RESET)


#: One marker frame's outcome: ``stamp`` (s) and ``status``.
FrameResult = collections.namedtuple('FrameResult', ['stamp', 'status'])


class OdomResult(collections.namedtuple('OdomResult', ['status', 'applied'])):
    """One odometry message's outcome: ``status`` and ``applied``, the :class:`FrameResult`
    of each queued marker frame this message's stamp released (in stamp order)."""

    def last_applied(self):
        """Stamp of the newest released frame that was used, or None."""
        used = [f.stamp for f in self.applied if f.status is Status.OK]
        return used[-1] if used else None
