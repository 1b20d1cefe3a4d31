"""When a new marker id enters the map: after agreeing sightings (the thesis' future work,
§12).

An id not in the map is a *candidate*; its sightings are kept as map positions. It is added
(by state augmentation with its latest sighting, whose correlation with the current robot
pose the filter must carry) once ``min_sightings`` of them lie within ``init_agreement``
metres of their median; a candidate not seen for ``candidate_timeout`` seconds is forgotten.
"""
import numpy as np

from ar_markers_correction.core.options import OptionTable, option

OPTIONS = OptionTable('landmark initialisation', [
    option('min_sightings', 3, 'sightings before a new landmark enters the map',
           group='landmark initialisation'),
    option('init_agreement', 0.15, 'm, those sightings must lie this close to their median',
           group='landmark initialisation'),
    option('candidate_timeout', 2.0, 's, a candidate not seen for this long is forgotten',
           group='landmark initialisation'),
])


class LandmarkInitializer(object):
    """The candidates of new landmarks (see the module docstring)."""

    def __init__(self, params):
        self.need = max(1, int(params['min_sightings']))
        self.agreement = float(params['init_agreement'])
        self.timeout = float(params['candidate_timeout'])
        self.candidates = {}          # id -> list of (stamp, map xy)

    def reset(self):
        self.candidates = {}

    def offer(self, stamp, mid, world):
        """One sighting of the unmapped id ``mid`` at the map position ``world`` (2,);
        True when its last ``min_sightings`` agree (add it, then call :meth:`accept`).
        When they disagree the oldest leaves, so the next sighting gets its chance."""
        seen = self.candidates.setdefault(mid, [])
        seen.append((stamp, world))
        if len(seen) < self.need:
            return False
        pts = np.array([w for _, w in seen[-self.need:]])
        med = np.median(pts, axis=0)
        if np.all(np.linalg.norm(pts - med, axis=1) <= self.agreement):
            return True
        del seen[0]
        return False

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
