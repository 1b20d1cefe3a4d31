"""Which landmark is which in the SLAM state, and the state a prior map starts from.

The SLAM state is ``[x, y, ψ, l_0x, l_0y, l_1x, ...]``; :class:`LandmarkBook` maps marker ids
to landmark slots (in the order they entered) and counts the accepted updates of each (what a
saved map records as ``observations``).
"""
from collections import OrderedDict

import numpy as np


def normalize_prior(landmarks):
    """``OrderedDict`` id → (mean (2,), cov (2, 2), observations) of a map file's
    ``{id: (mean, cov, observations)}`` (what :func:`map_file.load_map` returns)."""
    return OrderedDict(
        (int(mid), (np.asarray(m, dtype=float).reshape(2),
                    np.asarray(c, dtype=float).reshape(2, 2), int(n)))
        for mid, (m, c, n) in landmarks.items())


def initial_state(pose, pose_cov, prior, joint=None):
    """``(x0, P0)`` of the SLAM filter: the robot at ``pose`` (3,) with ``pose_cov`` (3, 3)
    and the landmarks of ``prior`` (see :func:`normalize_prior`), uncorrelated with the robot;
    among themselves with the ``joint`` covariance (2n, 2n) when given, else each with its own
    covariance and uncorrelated."""
    x0 = np.concatenate([pose] + [np.asarray(m, dtype=float) for m, _, _ in prior.values()])
    blocks = [pose_cov] + [np.asarray(c, dtype=float) for _, c, _ in prior.values()]
    P0 = np.zeros((len(x0), len(x0)))
    i = 0
    for b in blocks:
        P0[i:i + len(b), i:i + len(b)] = b
        i += len(b)
    if joint is not None:
        P0[3:, 3:] = joint
    return x0, P0


class LandmarkBook(object):
    """Marker id ↔ landmark slot, and the accepted updates per landmark."""

    def __init__(self, prior=None):
        prior = prior or OrderedDict()
        self.ids = [int(i) for i in prior]                          # slot -> marker id
        self.index = dict((mid, s) for s, mid in enumerate(self.ids))  # marker id -> slot
        self.observations = [int(n) for _, _, n in prior.values()]  # slot -> accepted updates

    def __len__(self):
        return len(self.ids)

    def __contains__(self, mid):
        return mid in self.index

    def clone(self):
        """A copy that later :meth:`add` calls and updates do not change."""
        out = LandmarkBook()
        out.ids, out.index, out.observations = (list(self.ids), dict(self.index),
                                                list(self.observations))
        return out

    def slot(self, mid):
        return self.index[mid]

    def add(self, mid):
        """A new landmark in the next slot (its first sighting counts as an update)."""
        self.index[mid] = len(self.ids)
        self.ids.append(mid)
        self.observations.append(1)

    def entries(self, x, P):
        """``OrderedDict`` id → (mean (2,), covariance (2, 2)) from the SLAM state."""
        out = OrderedDict()
        for s, mid in enumerate(self.ids):
            i = 3 + 2 * s
            out[mid] = (x[i:i + 2].copy(), P[i:i + 2, i:i + 2].copy())
        return out
