"""Late marker frames applied at their own stamp: the pipeline's saved states.

A frame that arrives after a newer one was applied (a slow detector, a loaded laptop, a
reordering transport) cannot be applied in place: the SLAM filter has moved past its stamp.
:class:`FrameHistory` keeps, for each frame applied in the last ``max_marker_age`` seconds of
odometry, the state of everything a frame changes *before* that frame was applied, with the
frame itself. A late frame stamped ``s`` then

1. restores the state saved before the first applied frame newer than ``s``,
2. is applied there (the odometry pieces since then are taken again from the timeline's log),
3. is followed by the later frames again, in stamp order.

The SLAM filter then holds exactly what the in-order run would hold: the odometry pieces do
not depend on the frames (the velocity filter never sees a marker), so re-filtering repeats
the in-order run's arithmetic operation for operation (decision in ``docs/decisions.md``,
"Late frames": re-filtering rather than an out-of-sequence update, which is exact only for
a linear model and cannot re-decide the gate or the new-landmark rules). The cost is that of
the frames re-applied, bounded by ``max_marker_age``.

:func:`clone` copies one component's state for the history: its own ``clone()`` when it has
one, for the package's filters a copy one level deep (arrays and containers copied, their
elements shared — these filters reassign their arrays rather than change elements of shared
ones), else ``copy.deepcopy``.
"""
import collections
import copy

import numpy as np

#: One applied frame: its stamp, its markers and the state before it.
Entry = collections.namedtuple('Entry', ['stamp', 'markers', 'state'])

_CONTAINERS = (list, dict, set, collections.deque)
_CONTAINER_TYPES = frozenset(_CONTAINERS + (collections.Counter, collections.OrderedDict))


def _one_level_types():
    """The package's classes whose state a one-level copy captures (their arrays are
    reassigned or copied before a change, never changed in place through a shared one)."""
    from ar_markers_correction.filters import TurtlebotEkfSlam, VelocityIntegrator
    return (TurtlebotEkfSlam, VelocityIntegrator)


def clone(obj):
    """A copy of ``obj`` that later changes to ``obj`` do not reach (see the module
    docstring): its own ``clone()``, a one-level copy for the package's filters, else
    ``copy.deepcopy`` (a student's class may keep its state in nested objects); None stays
    None."""
    if obj is None:
        return None
    own = getattr(obj, 'clone', None)
    if own is not None:
        return own()
    if type(obj) not in _one_level_types():
        return copy.deepcopy(obj)
    state = dict(vars(obj))
    for name, value in state.items():
        kind = type(value)
        if kind is np.ndarray:
            state[name] = value.copy()
        elif kind in _CONTAINER_TYPES or isinstance(value, _CONTAINERS):
            state[name] = copy.copy(value)
    out = object.__new__(type(obj))       # what copy.copy does for these classes, cheaper
    out.__dict__.update(state)
    return out


class FrameHistory(object):
    """The frames applied in the last ``horizon`` seconds, each with the state before it.

    Parameters
    ----------
    horizon : float
        Seconds of odometry behind the newest one for which frames are kept
        (``max_marker_age``).
    """

    def __init__(self, horizon):
        self.horizon = float(horizon)
        self.entries = []

    def clear(self):
        """Forget every frame (a reset, or a pose set from outside: no frame may be applied
        before it)."""
        self.entries = []

    def record(self, stamp, markers, state):
        """Frame ``markers`` at ``stamp`` is about to be applied on ``state`` (what
        :meth:`rewind` gives back)."""
        self.entries.append(Entry(stamp, markers, state))

    def prune(self, t_odom):
        """Drop the frames older than ``t_odom - horizon`` (they can no longer be needed)."""
        horizon = t_odom - self.horizon
        k = 0
        while k < len(self.entries) and self.entries[k].stamp < horizon:
            k += 1
        if k:
            del self.entries[:k]

    def rewind(self, stamp):
        """For a late frame at ``stamp``: ``(state, later)``, the state saved before the first
        kept frame newer than ``stamp`` and ``[(stamp, markers)]`` of that frame and the ones
        after it, all removed from the history (the caller applies them again); None when no
        kept frame is newer than ``stamp``."""
        k = len(self.entries)
        while k > 0 and self.entries[k - 1].stamp > stamp:
            k -= 1
        if k == len(self.entries):
            return None
        later = [(e.stamp, e.markers) for e in self.entries[k:]]
        state = self.entries[k].state
        del self.entries[k:]
        return state, later

    def __len__(self):
        return len(self.entries)
