"""Time alignment of odometry and marker frames: the pipeline's stamp bookkeeping.

Odometry arrives in stamp order, marker frames a little late (the camera, the detector and
the corrector's latency) or a little early (a frame newer than the last odometry). The SLAM
filter must be predicted to each frame's own stamp, so :class:`Timeline` keeps

* the integrated increment since the last SLAM step, split into the recent *segments*
  (pieces ``(start, end, twist, extra)`` of the last ``max_marker_age`` s, which a late
  frame may still need to split) and the *committed* older part;
* the frames newer than the odometry (*pending*, at most ``max_queued_frames``), released
  by the odometry message that reaches their stamp — no extrapolation.

Rules (see ``docs/decisions.md`` "Timing rules"): odometry older than or equal to the last
one is stale; a jump backwards by more than ``reset_jump`` seconds is a reset; a frame older
than the last frame is stale, older than the odometry by more than ``max_marker_age`` (or
than the oldest kept segment) too old.
"""
import copy

from ar_markers_correction.core.history import NoHistory
from ar_markers_correction.filters.integrator import VelocityIntegrator
from ar_markers_correction.core.options import OptionTable, option
from ar_markers_correction.core.outcomes import Status

OPTIONS = OptionTable('timing', [
    option('reset_jump', 1.0, 's, odometry jumping backwards by more than this resets the filter',
           group='timing'),
    option('max_marker_age', 0.25,
           's, marker frames older than the newest odometry by more are dropped', group='timing'),
    option('max_queued_frames', 30,
           'frames waiting for the odometry to reach their stamp (~2 s at 15 Hz)', group='timing'),
])


def _clone(integ):
    """An independent copy of an integrator: ``copy.deepcopy``; for the package's
    :class:`VelocityIntegrator`, whose attributes are arrays, containers of immutable
    decisions and scalars, a copy of each of them (the same result, ~10x faster)."""
    if type(integ) is not VelocityIntegrator:
        return copy.deepcopy(integ)
    out = copy.copy(integ)
    for name, value in vars(integ).items():
        if hasattr(value, 'copy'):
            setattr(out, name, value.copy())
    return out


class Timeline(object):
    """Stamps, increments and waiting frames of the pipeline (see the module docstring).

    Parameters
    ----------
    params : dict
        A merged parameter dict with every key of :data:`OPTIONS`.
    motion : motion_model.MotionModel
        Integrates the pieces and makes fresh integrators.
    recorder : object, optional
        ``add_piece(start, end, twist, extra)`` is called for every integrated piece.
    """

    def __init__(self, params, motion, recorder=None):
        self.motion = motion
        self.recorder = recorder if recorder is not None else NoHistory()
        self.reset_jump = float(params['reset_jump'])
        self.max_age = float(params['max_marker_age'])
        self.max_queued = int(params['max_queued_frames'])
        self.reset()

    def reset(self):
        """No stamps, no increments, no frames waiting."""
        self.integrator = self.motion.new_integrator()   # increments since the last SLAM step
        self.committed = self.motion.new_integrator()    # ... of the pieces no frame can need
        self.segments = []          # (start, end, twist, extra) of the last max_marker_age s
        self.t_odom = None          # stamp of the last odometry processed
        self.t_integrated = None    # stamp up to which the increments reach
        self.t_frame = None         # stamp of the last marker frame received
        self.pending = []           # frames newer than the odometry: (stamp, markers)

    # -- odometry ------------------------------------------------------------------------
    def odom_order(self, stamp):
        """None for a stamp after the last odometry (or the first one), else
        :attr:`Status.RESET` (a jump backwards beyond ``reset_jump``) or
        :attr:`Status.STALE`."""
        if self.t_odom is None or stamp > self.t_odom:
            return None
        return Status.RESET if self.t_odom - stamp > self.reset_jump else Status.STALE

    def start(self, stamp):
        """The first odometry stamp: the origin of the increments."""
        self.t_odom = self.t_integrated = stamp

    def advance(self, stamp, twist):
        """One later odometry message: the motion model steps, the piece up to ``stamp`` is
        integrated (before or after the velocity update, as the model says)."""
        self.motion.step(stamp - self.t_odom, twist, lambda: self.integrate_to(stamp))
        self.t_odom = stamp

    def integrate_to(self, stamp):
        """Integrate the filtered twist from ``t_integrated`` to ``stamp``; pieces older than
        ``max_marker_age`` behind it are folded into the committed increment."""
        if self.t_integrated is None or stamp <= self.t_integrated:
            return
        seg = self.motion.piece(self.t_integrated, stamp)
        self.motion.integrate_piece(self.integrator, *seg)
        self.segments.append(seg)
        self.recorder.add_piece(*seg)
        self.t_integrated = stamp
        horizon = stamp - self.max_age
        while self.segments and self.segments[0][1] < horizon:
            self.motion.integrate_piece(self.committed, *self.segments.pop(0))

    # -- frames --------------------------------------------------------------------------
    def admit_frame(self, stamp):
        """Where a frame stamped ``stamp`` goes: :attr:`Status.STALE` (older than the last
        frame), :attr:`Status.NO_ODOM`, :attr:`Status.QUEUED` (newer than the odometry: call
        :meth:`queue`) or :attr:`Status.OK` (apply it now)."""
        if self.t_frame is not None and stamp < self.t_frame:
            return Status.STALE
        if self.t_odom is None:
            return Status.NO_ODOM
        self.t_frame = stamp
        return Status.QUEUED if stamp > self.t_odom else Status.OK

    def queue(self, stamp, markers):
        """Keep a frame until the odometry reaches it; True when the queue overflowed and
        its oldest frame was dropped."""
        self.pending.append((stamp, markers))
        if len(self.pending) > self.max_queued:
            self.pending.pop(0)
            return True
        return False

    def next_due(self):
        """The oldest waiting frame the odometry has reached, removed from the queue, or
        None."""
        if self.pending and self.pending[0][0] <= self.t_odom:
            return self.pending.pop(0)
        return None

    def too_old(self, stamp):
        """True when the increments needed to reach ``stamp`` are no longer kept."""
        return self.t_odom - stamp > self.max_age or bool(
            self.segments and stamp < self.segments[0][0])

    def increment_to(self, stamp):
        """The increment from the last SLAM step up to ``stamp`` (an integrator: x, P),
        exactly: the odometry newer than ``stamp`` is integrated again from ``stamp`` on
        into the new current increment, so nothing is counted twice or lost."""
        upto = _clone(self.committed)
        rest = self.motion.new_integrator()
        kept = []
        for a, b, v, extra in self.segments:
            if a < stamp:
                self.motion.integrate_piece(upto, a, min(b, stamp), v, extra)
            if b > stamp:
                self.motion.integrate_piece(rest, max(a, stamp), b, v, extra)
                kept.append((max(a, stamp), b, v, extra))
        self.integrator = rest
        self.committed = self.motion.new_integrator()
        self.segments = kept
        return upto
