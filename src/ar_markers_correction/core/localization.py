"""``mode: localization``: the robot pose on a saved map, from anywhere, and back after a kidnap.

:class:`MapLocalizer` owns a :class:`schmidt.SchmidtLocalizer` (the pose filter; the map's
landmarks are consider parameters) and a window of the last frames for
:class:`map_fix.MapFixer` (the pose in closed form from sightings of two or more landmarks).
Its states:

``lost``
    No pose: at the start without an initial pose (``localization_start: map_fix``), after a
    kidnap, or with no map. Every frame enters the window; the first window that gives a fix
    starts the filter there (``localized``). The pipeline publishes no pose meanwhile and
    :meth:`reason` says why.
``tentative``
    A pose that only a prior supports: ``/initialpose``, ``~set_pose``,
    ``localization_start: initial_pose``. The filter runs; as soon as the window gives a fix
    it is compared with the filter (χ², 3 dof, at ``gate_probability``): agreeing, the pose is
    confirmed (``tracking``); contradicting, the filter restarts at the fix (``relocalized``:
    a wrong initial pose with one landmark in view survives until a second landmark is seen).
``tracking``
    The filter runs. ``relocalize_after_frames`` frames in a row whose known landmarks all
    fail the gate mean the robot is not where the filter thinks (a kidnap, a slip): the
    window restarts at the first of those frames (the frames before were taken before the
    robot was moved: their odometry does not know it) and the state is ``lost``, trying a fix
    at once. When only *some* landmarks fail the gate for that many frames in a row, the window
    of those frames is fixed and compared as in ``tentative``: a misread id is outvoted, a
    wrong pose held by one landmark is corrected.

Unmapped ids are ignored and counted (``unmapped_ignored``); with
``localization_add_landmarks`` they enter the map after agreeing sightings
(:mod:`landmark_init`) as consider parameters too (:meth:`SchmidtLocalizer.add_landmark`).
"""
import collections
import copy
import math

import numpy as np

from ar_markers_correction.core.map_file import block_diagonal
from ar_markers_correction.core.map_fix import MapFixer, WindowFrame
from ar_markers_correction.core.options import OptionTable, option
from ar_markers_correction.core.schmidt import ConsideredMap, SchmidtLocalizer
from ar_markers_correction.filters.ekf import GATED
from ar_markers_correction.filters.gating import chi2_threshold

OPTIONS = OptionTable('localization', [
    option('mode', 'slam', 'slam: build the map and localize on it; localization: on the saved '
           'map (map_file), robot pose only, the map fixed with its uncertainty',
           choices=('slam', 'localization'), group='localization'),
    option('localization_start', 'map_fix',
           'map_fix: no pose until two known landmarks give one; initial_pose: start at '
           'initial_pose (σ initial_pose_sigma), tentative until the map confirms it',
           choices=('map_fix', 'initial_pose'), group='localization'),
    option('localization_add_landmarks', False,
           'unmapped ids enter the map (as fixed landmarks) instead of being ignored',
           group='localization'),
    option('relocalize_after_frames', 3,
           'frames in a row with known landmarks outside the gate before relocalizing',
           group='localization'),
    option('relocalization_window', 10.0, 's of frames a map fix may use (two landmarks '
           'seen one at a time, with the odometry between)', group='localization'),
    option('relocalization_window_frames', 60, 'frames a map fix may use at most',
           group='localization'),
    option('relocalization_max_sigma', [0.3, 0.2],
           'm, rad: a map fix less certain than this waits for more sightings', shape=2,
           group='localization'),
    option('relocalization_max_pairs', 40, 'sightings a map fix uses at most (the newest)',
           group='localization'),
])

LOST, TENTATIVE, TRACKING = 'lost', 'tentative', 'tracking'
#: Counters of the localizer (added to the pipeline's).
COUNTERS = ('localized', 'relocalized', 'kidnaps', 'inflations', 'unmapped_ignored',
            'frames_unlocalized')


def _gated(decision):
    return not decision.accepted and getattr(decision, 'reason', GATED) == GATED


def _all_gated(decisions):
    return bool(decisions) and all(_gated(d) for d in decisions)


def considered_map(prior, joint=None):
    """A :class:`ConsideredMap` of a prior map (``OrderedDict`` id → (mean, cov, n)) and its
    joint covariance (block diagonal of the marginals when None)."""
    ids = list(prior)
    means = np.array([prior[i][0] for i in ids]).reshape(len(ids), 2)
    if joint is None:
        joint = block_diagonal([prior[i][1] for i in ids])
    return ConsideredMap(ids, means, joint)


class MapLocalizer(object):
    """The localization mode's state machine (module docstring).

    Parameters
    ----------
    params : dict
        Merged pipeline options (:data:`OPTIONS`, ``gate_probability``).
    cmap : ConsideredMap
    counters : dict, optional
        Where :data:`COUNTERS` are counted (the pipeline's, so that they outlive a reset).
    """

    def __init__(self, params, cmap, counters=None):
        self.map = cmap
        self.gate_probability = float(params['gate_probability'])
        self.fixer = MapFixer(self.gate_probability, params['relocalization_max_sigma'],
                              params['relocalization_max_pairs'])
        self.after = max(1, int(params['relocalize_after_frames']))
        self.window_s = float(params['relocalization_window'])
        self.window = collections.deque(maxlen=max(2, int(params['relocalization_window_frames'])))
        self.counters = counters if counters is not None else collections.OrderedDict()
        for k in COUNTERS:
            self.counters.setdefault(k, 0)
        self.filter = None
        self.state = LOST
        self._lost_why = 'no map' if not len(cmap) else 'no pose yet'
        self._reason = self._lost_why
        self.all_gated = []        # frames of the current streak of all-gated frames
        self.some_gated = []       # ... of frames with at least one gated landmark

    # -- state ---------------------------------------------------------------------------
    def clone(self, counters):
        """A copy that later frames do not change, counting into ``counters``. Shared with
        the original: the map's arrays (:meth:`ConsideredMap.add` replaces them, never writes
        into them) and the window's frames (never changed once made)."""
        out = copy.copy(self)
        out.counters = counters
        out.map = copy.copy(self.map)
        out.map.ids, out.map.index = list(self.map.ids), dict(self.map.index)
        out.window = copy.copy(self.window)
        out.all_gated, out.some_gated = list(self.all_gated), list(self.some_gated)
        if self.filter is not None:
            out.filter = copy.copy(self.filter)
            out.filter.map = out.map
            out.filter.x, out.filter.P = self.filter.x.copy(), self.filter.P.copy()
            out.filter.P_rL = self.filter.P_rL.copy()
        return out

    def localized(self):
        return self.filter is not None

    def reason(self):
        """Why there is no pose (or what the pose rests on), for ``/diagnostics``."""
        return self._reason

    def robot(self):
        """``(pose (3,), covariance (3, 3))`` or None while lost."""
        return None if self.filter is None else self.filter.robot_pose()

    def set_pose(self, pose, cov, why='initial pose'):
        """Start the filter at ``pose`` with ``cov`` (uncorrelated with the map), tentative."""
        self.filter = SchmidtLocalizer(self.map, pose, cov, None, self.gate_probability)
        self.state = TENTATIVE
        self._reason = '%s, not yet confirmed by two known landmarks' % why
        self.all_gated, self.some_gated = [], []

    def lose(self, why):
        """No pose any more (``why`` goes to :meth:`reason`)."""
        self.filter = None
        self.state = LOST
        self._lost_why = self._reason = why

    def _start_at(self, fix, counter, why):
        self.filter = SchmidtLocalizer(self.map, fix.pose, fix.cov, fix.cross,
                                       self.gate_probability)
        self.state = TRACKING
        self.counters[counter] += 1
        self._reason = '%s: fix from landmarks %s' % (why, ', '.join(str(i) for i in fix.ids))
        self.all_gated, self.some_gated = [], []

    # -- frames --------------------------------------------------------------------------
    def on_frame(self, stamp, inc, inc_cov, known):
        """One frame: the increment since the last frame (3,), (3, 3) and the sightings of
        mapped landmarks ``[(id, y, R)]``. Returns the gate decisions of the sightings (empty
        when the frame was not fused: lost, or used for the fix)."""
        frame = WindowFrame(stamp, np.asarray(inc, dtype=float), np.asarray(inc_cov, dtype=float),
                            list(known))
        self.window.append(frame)
        while self.window and stamp - self.window[0].stamp > self.window_s:
            self.window.popleft()
        if self.filter is None:
            self.counters['frames_unlocalized'] += 1
            self._try_fix('localized', 'localized')
            return []
        self.filter.prediction(frame.inc, frame.inc_cov)
        if not known:
            return []
        decisions = self._update(known)
        self._watch(frame, decisions)
        return decisions

    def _update(self, known):
        """The gated update with ``known``; when every sighting fails the gate, the robot's
        covariance is doubled and the frame tried again (at most 3 times, never beyond
        ``relocalization_max_sigma``): a slip of a few centimetres is absorbed, a kidnap is
        not and goes to :meth:`_watch`."""
        args = ([y for _, y, _ in known], [R for _, _, R in known], [m for m, _, _ in known])
        decisions = self.filter.update_batch(*args)
        for _ in range(3):
            if not _all_gated(decisions):
                break
            P = self.filter.P
            if (math.sqrt(2.0 * max(P[0, 0], P[1, 1])) > self.fixer.max_sigma[0]
                    or math.sqrt(2.0 * P[2, 2]) > self.fixer.max_sigma[1]):
                break
            self.filter.P = 2.0 * P
            self.counters['inflations'] += 1
            decisions = self.filter.update_batch(*args)
        return decisions

    def _try_fix(self, counter, why, frames=None):
        fix, reason = self.fixer.fix_shrinking(self.window if frames is None else frames,
                                               self.map)
        if fix is not None:
            self._start_at(fix, counter, why)
        elif self.filter is None:
            self._reason = '%s; %s' % (self._lost_why, reason)
        return fix

    def _watch(self, frame, decisions):
        """The gate's verdicts on this frame: confirm, correct or lose the pose."""
        gated = [_gated(d) for d in decisions]
        self.all_gated = self.all_gated + [frame] if all(gated) else []
        self.some_gated = self.some_gated + [frame] if any(gated) else []
        if len(self.all_gated) >= self.after:
            streak = self.all_gated
            self.counters['kidnaps'] += 1
            self.lose('kidnapped or slipped: %d frames of known landmarks all outside the gate'
                      % len(streak))
            while self.window and self.window[0].stamp < streak[0].stamp:
                self.window.popleft()
            self._try_fix('relocalized', 'relocalized after a kidnap')
        elif self.state == TENTATIVE:
            self._verify(list(self.window), 'initial pose contradicted by the map')
        elif len(self.some_gated) >= self.after:
            self._verify(self.some_gated, 'pose contradicted by the map')
            self.some_gated = []

    def _verify(self, frames, why):
        """Compare the filter with a fix of ``frames``: confirm it, or restart at the fix."""
        fix, _ = self.fixer.fix_shrinking(frames, self.map)
        if fix is None:
            return
        pose, P = self.filter.robot_pose()
        d = pose - fix.pose
        d[2] = math.atan2(math.sin(d[2]), math.cos(d[2]))
        d2 = float(d.dot(np.linalg.solve(P + fix.cov, d)))
        if d2 > chi2_threshold(self.gate_probability, 3):
            self._start_at(fix, 'relocalized', why)
        elif self.state == TENTATIVE:
            self.state = TRACKING
            self._reason = 'confirmed by landmarks %s' % ', '.join(str(i) for i in fix.ids)

    def add_landmark(self, mid, y, R):
        """An unmapped id whose sightings agreed (``localization_add_landmarks``)."""
        if self.filter is not None and self.state == TRACKING:
            self.filter.add_landmark(mid, y, R)
            return True
        return False
