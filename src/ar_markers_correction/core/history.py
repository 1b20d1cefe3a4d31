"""What the EKF consumed, recorded for the smoother (``EkfSlamPipeline(history=True)``).

:class:`RunHistory` holds the run: every integrated odometry piece and every applied marker
frame with the sightings as the filter used them, the initial pose prior and a prior map.
:class:`HistoryRecorder` is the pipeline's recorder (restarted by every reset);
:class:`NoHistory` the recorder of a pipeline that does not record. Its memory grows with the
run (``docs/decisions.md``, "Smoothing a run").
"""
from collections import OrderedDict

import numpy as np


class RunHistory(object):
    """What the EKF consumed, for :func:`build_problem`.

    Parameters
    ----------
    pose0 : array (3,)
        The filter's initial pose.
    cov0 : array (3, 3)
        Its covariance (the prior of the first key).
    prior_landmarks : dict, optional
        ``{id: (mean (2,), cov (2, 2))}`` of a prior map.
    """

    def __init__(self, pose0, cov0, prior_landmarks=None):
        self.pose0 = np.asarray(pose0, dtype=float).reshape(3).copy()
        self.cov0 = np.asarray(cov0, dtype=float).reshape(3, 3).copy()
        self.prior_landmarks = OrderedDict(
            (int(k), (np.asarray(m, dtype=float).reshape(2), np.asarray(c, dtype=float)
                      .reshape(2, 2))) for k, (m, c) in (prior_landmarks or {}).items())
        self.t0 = None
        self.pieces = []      # (start, end, twist (3,), extra): contiguous, in time order
        self.frames = []      # (stamp, [(id, y (2,), R (2, 2))], filtered pose (3,))

    def add_piece(self, start, end, twist, extra=None):
        """One integrated odometry piece (the pipeline's ``_integrate``)."""
        if self.t0 is None:
            self.t0 = float(start)
        self.pieces.append((float(start), float(end), np.asarray(twist, dtype=float).copy(),
                            extra))

    def add_frame(self, stamp, sightings, filtered_pose, inflation=None):
        """One applied marker frame: its sightings ``(id, y, R)``, the pose after it and the
        covariance the EKF added to its robot block there (``lost_robot_inflation``, (3, 3)
        in the map frame; None = none)."""
        infl = None if inflation is None or not np.any(inflation) else \
            np.asarray(inflation, dtype=float).reshape(3, 3).copy()
        self.frames.append((float(stamp), [(int(i), np.asarray(y, dtype=float).reshape(2),
                                            np.asarray(R, dtype=float).reshape(2, 2))
                                           for i, y, R in sightings],
                            np.asarray(filtered_pose, dtype=float).reshape(3).copy(), infl))

    def snapshot(self):
        """A copy that later :meth:`add_piece` / :meth:`add_frame` calls do not change."""
        out = RunHistory(self.pose0, self.cov0, self.prior_landmarks)
        out.t0 = self.t0
        out.pieces = list(self.pieces)
        out.frames = list(self.frames)
        return out

    @property
    def t_end(self):
        return self.pieces[-1][1] if self.pieces else self.t0

    def __len__(self):
        return len(self.pieces)


class NoHistory(object):
    """The recorder of a pipeline created with ``history=False``: records nothing."""

    enabled = False

    def restart(self, pose0, cov0, prior_landmarks=None):
        pass

    def add_piece(self, start, end, twist, extra=None):
        pass

    def add_frame(self, stamp, sightings, filtered_pose, inflation=None):
        pass

    def __len__(self):
        return 0

    def frame_count(self):
        """Frames recorded (what :meth:`truncate_frames` goes back to)."""
        return 0

    def truncate_frames(self, n):
        """Forget the frames recorded after the first ``n`` (they are applied again)."""

    def snapshot(self):
        raise RuntimeError('smoothing needs EkfSlamPipeline(..., history=True)')


class HistoryRecorder(NoHistory):
    """Records into a :class:`RunHistory`, a new one at every :meth:`restart`."""

    enabled = True

    def __init__(self):
        self.history = None

    def restart(self, pose0, cov0, prior_landmarks=None):
        """A new run starts at ``pose0`` (3,) with covariance ``cov0`` (3, 3) on a prior map
        ``{id: (mean, cov)}``."""
        self.history = RunHistory(pose0, cov0, prior_landmarks)

    def add_piece(self, start, end, twist, extra=None):
        self.history.add_piece(start, end, twist, extra)

    def add_frame(self, stamp, sightings, filtered_pose, inflation=None):
        self.history.add_frame(stamp, sightings, filtered_pose, inflation)

    def __len__(self):
        return 0 if self.history is None else len(self.history)

    def frame_count(self):
        return 0 if self.history is None else len(self.history.frames)

    def truncate_frames(self, n):
        if self.history is not None:
            del self.history.frames[n:]

    def snapshot(self):
        """A copy of the history that later messages do not change."""
        return self.history.snapshot()
