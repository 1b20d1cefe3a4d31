"""Time alignment of odometry and marker frames: the pipeline's stamp bookkeeping.

Odometry arrives in stamp order, marker frames late (the camera, the detector and the
corrector's latency, a loaded machine) or early (a frame newer than the last odometry). The
SLAM filter must be predicted to each frame's own stamp, so :class:`Timeline` keeps

* the integrated increment since the last SLAM step, split into the recent *segments*
  (pieces ``(start, end, twist, extra)`` of the last ``max_marker_age`` s, which a late
  frame may still need to split) and the *committed* older part;
* a *log* of the pieces of the last ``max_marker_age`` s, from which a state restored by
  :meth:`Timeline.restore` takes the odometry again (:mod:`rewind`);
* the frames newer than the odometry (*pending*, in stamp order, at most
  ``max_queued_frames``), released by the odometry message that reaches their stamp — no
  extrapolation.

Rules (see ``docs/decisions.md`` "Timing rules"): odometry older than or equal to the last
one is stale; a jump backwards by more than ``reset_jump`` seconds is a reset; a frame older
than the last applied frame is *late* (:attr:`Status.STALE` here: the pipeline re-filters
it), older than the odometry by more than ``max_marker_age`` too old.
"""
import bisect

from ar_markers_correction.core.history import NoHistory
from ar_markers_correction.core.options import OptionTable, option
from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.rewind import clone
from ar_markers_correction.filters.float_state import floats_of

OPTIONS = OptionTable('timing', [
    option('reset_jump', 1.0, 's, odometry jumping backwards by more than this resets the filter',
           group='timing'),
    option('max_marker_age', 2.0,
           's, marker frames older than the newest odometry by more are dropped; younger late '
           'ones are applied at their own stamp', group='timing'),
    option('max_queued_frames', 300,
           'frames waiting for the odometry to reach their stamp (10 s at 30 Hz)', group='timing'),
])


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
        self._integrator = self.motion.new_integrator()  # increments since the last SLAM step
        self.committed = self.motion.new_integrator()    # ... of the pieces no frame can need
        self.segments = []          # (start, end, twist, extra) of the last max_marker_age s
        self.t_odom = None          # stamp of the last odometry processed
        self.t_integrated = None    # stamp up to which the increments reach
        self.t_step = None          # stamp of the last SLAM step (the last applied frame)
        self.pending = []           # frames newer than the odometry: (stamp, markers)
        self.log = []               # the pieces of the last max_marker_age s
        self._after = []            # the increment's (x, P) floats after each segment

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
        self.recorder.add_piece(*seg)
        self.log.append(seg)
        horizon = stamp - self.max_age
        k = 0
        while k < len(self.log) and self.log[k][0] < horizon:
            k += 1
        del self.log[:k]
        self._take(seg)

    def _take(self, seg):
        """The piece ``seg`` joins the increments (and the segments, the oldest of which
        fold into the committed increment)."""
        if self._integrator is not None:
            self.motion.integrate_piece(self._integrator, *seg)
        self._note_after(self._integrator)
        self.segments.append(seg)
        self.t_integrated = seg[1]
        horizon = seg[1] - self.max_age
        while self.segments and self.segments[0][1] < horizon:
            self.motion.integrate_piece(self.committed, *self.segments.pop(0))
            if self._after is not None:
                del self._after[0]

    def _note_after(self, integ):
        """Keep the increment's state after the segment just integrated into ``integ`` (for
        :meth:`increment_to`); without a :class:`float_state.FloatState` increment, none."""
        if self._after is not None:
            floats = None if integ is None else floats_of(integ)
            if floats is None:
                self._after = None
            else:
                self._after.append(floats)

    # -- saved states (:mod:`rewind`) ----------------------------------------------------
    def checkpoint(self):
        """The increments as they are now (what :meth:`restore` takes back)."""
        return (clone(self._integrator), clone(self.committed), list(self.segments),
                self.t_integrated, self.t_step)

    def restore(self, saved):
        """Back to the increments of a :meth:`checkpoint`; the odometry pieces logged since
        it are integrated again: the increments of the same odometry without the frames
        applied after the checkpoint."""
        integrator, committed, segments, t_integrated, self.t_step = saved
        self._integrator, self.committed, self.segments = integrator, committed, list(segments)
        self.t_integrated = t_integrated
        self._after = None
        for seg in self.log:
            if seg[0] >= t_integrated:
                self._take(seg)

    # -- frames --------------------------------------------------------------------------
    def admit_frame(self, stamp):
        """Where a frame stamped ``stamp`` goes: :attr:`Status.NO_ODOM`,
        :attr:`Status.QUEUED` (newer than the odometry: call :meth:`queue`),
        :attr:`Status.STALE` (older than the last applied frame: late) or :attr:`Status.OK`
        (apply it now)."""
        if self.t_odom is None:
            return Status.NO_ODOM
        if stamp > self.t_odom:
            return Status.QUEUED
        if self.t_step is not None and stamp < self.t_step:
            return Status.STALE
        return Status.OK

    def queue(self, stamp, markers):
        """Keep a frame until the odometry reaches it (in stamp order, after the frames of
        the same stamp); True when the queue overflowed and its oldest frame was dropped."""
        k = bisect.bisect_right([s for s, _ in self.pending], stamp)
        self.pending.insert(k, (stamp, markers))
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

    @property
    def integrator(self):
        """The increment since the last SLAM step up to :attr:`t_integrated` (x, P): the
        committed increment and the segments after it, integrated in order — after a frame
        only when asked, so that re-filtered frames do not integrate it each."""
        if self._integrator is None:
            integ = clone(self.committed)
            self._after = []
            for seg in self.segments:
                self.motion.integrate_piece(integ, *seg)
                self._note_after(integ)
            self._integrator = integ
        return self._integrator

    def too_old(self, stamp):
        """True when the increments needed to reach ``stamp`` are no longer kept."""
        return self.t_odom - stamp > self.max_age or bool(
            self.segments and stamp < self.segments[0][0])

    def _integrated_before(self, stamp):
        """``(increment, k)``: a copy of the increment over the first ``k`` segments, all of
        which end by ``stamp`` (k = 0: a copy of the committed increment)."""
        after, segs = self._after, self.segments
        if after is None or self._integrator is None or len(after) != len(segs):
            return clone(self.committed), 0
        k = 0
        while k < len(segs) and segs[k][1] <= stamp:
            k += 1
        if k == 0:
            return clone(self.committed), 0
        upto = clone(self._integrator)
        upto.set_floats(*after[k - 1])
        return upto, k

    def increment_to(self, stamp):
        """The increment from the last SLAM step up to ``stamp`` (an integrator: x, P),
        exactly: the odometry newer than ``stamp`` is integrated again from ``stamp`` on
        into the new current increment, so nothing is counted twice or lost. The segments
        that end by ``stamp`` are not integrated again when the current increment's state
        after them is kept (the same numbers: the same steps from the same state)."""
        upto, k = self._integrated_before(stamp)
        kept = []
        for a, b, v, extra in self.segments[k:]:
            if a < stamp:
                self.motion.integrate_piece(upto, a, min(b, stamp), v, extra)
            if b > stamp:
                kept.append((max(a, stamp), b, v, extra))
        self._integrator = None            # built when asked (:attr:`integrator`)
        self._after = None
        self.committed = self.motion.new_integrator()
        self.segments = kept
        self.t_step = stamp
        return upto
