"""When a new marker id enters the map: after agreeing, frequent sightings away from the
mapped landmarks (the thesis' future work, §12).

An id not in the map is a *candidate*; its sightings are kept as map positions with the
number of the frame they came in (:meth:`LandmarkInitializer.frame` counts the frames). It is
added (by state augmentation with its latest sighting, whose correlation with the current
robot pose the filter must carry) once

* its last ``min_sightings`` sightings lie within ``init_agreement`` metres of their median,
  and
* it was seen in at least ``init_min_fraction`` of the last ``init_window`` frames (an id
  seen only now and then is a misread of another marker: a detector reading marker 24 as 177
  in 15 % of the frames, docs/realsense.md §6).

A sighting within ``init_exclusion`` metres of a mapped landmark is not a candidate's: two
markers are never that close, so it is a misread of that landmark (the pipeline counts it as
``misreads_suspected``). A candidate not seen for ``candidate_timeout`` seconds is forgotten.
A mapped id seen where its landmark is not fails the filter's χ² gate and moves nothing.
"""
import copy
import math

import numpy as np

from ar_markers_correction.core.options import OptionTable, option

OPTIONS = OptionTable('landmark initialisation', [
    option('min_sightings', 3, 'sightings before a new landmark enters the map',
           group='landmark initialisation'),
    option('init_agreement', 0.15, 'm, those sightings must lie this close to their median',
           group='landmark initialisation'),
    option('candidate_timeout', 2.0, 's, a candidate not seen for this long is forgotten',
           group='landmark initialisation'),
    option('init_window', 7, 'frames over which a candidate\'s sighting rate is judged',
           group='landmark initialisation'),
    option('init_min_fraction', 0.85, 'a candidate must be seen in this fraction of the last '
           'init_window frames (0 = any rate)', group='landmark initialisation'),
    option('init_exclusion', 0.25, 'm, a candidate sighting this close to a mapped landmark is '
           'a misread of it (0 = off)', group='landmark initialisation'),
])


class LandmarkInitializer(object):
    """The candidates of new landmarks (see the module docstring)."""

    def __init__(self, params):
        self.need = max(1, int(params['min_sightings']))
        self.agreement = float(params['init_agreement'])
        self.timeout = float(params['candidate_timeout'])
        self.window = max(1, int(params['init_window']))
        fraction = float(params['init_min_fraction'])
        #: sightings a candidate needs within the window (0: no rate condition)
        self.need_in_window = int(math.ceil(fraction * self.window - 1e-9)) if fraction > 0 else 0
        self.exclusion = float(params['init_exclusion'])
        self.frames = 0
        self.candidates = {}          # id -> list of (stamp, map xy, frame number)

    def reset(self):
        self.candidates = {}
        self.frames = 0

    def clone(self):
        """A copy that later sightings do not change."""
        out = copy.copy(self)
        out.candidates = dict((mid, list(seen)) for mid, seen in self.candidates.items())
        return out

    def frame(self):
        """A new camera frame begins (the sightings offered next belong to it)."""
        self.frames += 1

    def near_mapped(self, world, landmarks):
        """True when ``world`` (2,) lies within ``init_exclusion`` of one of ``landmarks``
        (an array of 2k map coordinates, x0 y0 x1 y1 ...): a misread, not a new marker."""
        pts = np.asarray(landmarks, dtype=float).reshape(-1, 2)
        if self.exclusion <= 0 or not len(pts):
            return False
        return bool(np.min(np.linalg.norm(pts - np.asarray(world, dtype=float), axis=1))
                    < self.exclusion)

    def offer(self, stamp, mid, world):
        """One sighting of the unmapped id ``mid`` at the map position ``world`` (2,);
        True when its last ``min_sightings`` agree and it is seen often enough (add it, then
        call :meth:`accept`). When they disagree the oldest leaves, so the next sighting gets
        its chance."""
        seen = self.candidates.setdefault(mid, [])
        seen.append((stamp, world, self.frames))
        if self.need_in_window:
            seen[:] = [s for s in seen if s[2] > self.frames - self.window]
        if len(seen) < self.need:
            return False
        pts = np.array([s[1] for s in seen[-self.need:]])
        med = np.median(pts, axis=0)
        if not np.all(np.linalg.norm(pts - med, axis=1) <= self.agreement):
            del seen[0]
            return False
        return len(seen) >= self.need_in_window

    def accept(self, mid):
        """``mid`` is in the map now: no longer a candidate."""
        del self.candidates[mid]

    def forget(self, stamp):
        """Drop the candidates not seen for ``candidate_timeout`` s; returns how many."""
        old = [mid for mid, seen in self.candidates.items()
               if stamp - seen[-1][0] > self.timeout]
        for mid in old:
            del self.candidates[mid]
        return len(old)
