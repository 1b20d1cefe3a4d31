"""The thesis' ``RosFilter`` without ROS: velocity EKF → integrator → EKF-SLAM, on stamps.

``turtlebotEKF.py`` (the node) and the offline runner both drive :class:`EkfSlamPipeline`;
it knows no rospy, so a bag replayed through it gives what the node computes. Data flow
(SPEC "EKF node"):

* every odometry message (stamp ``t``, twist ``[vx, vy, w]``) moves the velocity filter and
  integrates the filtered twist into the increment since the last SLAM step
  (:mod:`motion_model`, :mod:`timeline`);
* every marker frame (stamp ``t_m``, markers in ``base_link``) predicts the SLAM filter with
  the increment up to ``t_m`` exactly (a frame newer than the odometry waits for it), then
  updates it with every known landmark in one gated batch (R from :mod:`measurement_model`;
  :mod:`lost_robot` when all of them fail the gate) and offers the unknown ids to
  :mod:`landmark_init`.

Every message gets a :class:`outcomes.Status`; every drop and decision is counted
(:meth:`EkfSlamPipeline.counters`). The choices behind the defaults and the figures measured
for them: ``docs/decisions.md``.
"""
import math
from collections import OrderedDict

import numpy as np

from ar_markers_correction.filters import TurtlebotEkfSlam, TurtlebotVelocityEkf, VelocityIntegrator
from ar_markers_correction.filters.ekf import GATED
from ar_markers_correction.core import (landmark_init, lost_robot, measurement_model,
                                        motion_model, timeline)
from ar_markers_correction.core.history import HistoryRecorder, NoHistory
from ar_markers_correction.core.landmark_map import LandmarkBook, initial_state, normalize_prior
from ar_markers_correction.core.options import OptionTable, combine, option
from ar_markers_correction.core.outcomes import FrameResult, OdomResult, Status
from ar_markers_correction.core.smoother import SmoothedRun, solve as solve_smoothing
from ar_markers_correction.core.smoother_problem import build_problem
from ar_markers_correction.core.transforms import (se2_compose, se2_compose_jacobians,
                                                   se2_transform_point)

SLAM_OPTIONS = OptionTable('EKF-SLAM', [
    option('initial_pose', [0.0, 0.0, 0.0], 'x (m), y (m), yaw (rad) of the start in the map frame',
           shape=3, group='EKF-SLAM'),
    option('initial_pose_sigma', [1e-3, 1e-3, 1e-3], 'std devs of the initial pose', shape=3,
           group='EKF-SLAM'),
    option('initial_pose_from_odom', True, 'start (and restart) at the first odometry pose',
           group='EKF-SLAM'),
    option('relocalization_sigma', [0.3, 0.3, 0.2],
           'initial pose σ (m, m, rad) when starting on a saved map', shape=3, group='EKF-SLAM'),
    option('gate_probability', 0.99, 'χ² gate of a sighting, 2 dof', group='EKF-SLAM'),
    option('first_estimate_jacobians', False,
           'FEJ-EKF: H at the first estimates (filters/slam.py); off = textbook',
           group='EKF-SLAM', experimental=True),
])

#: Every option of the pipeline, grouped by component.
OPTIONS = combine('EKF', SLAM_OPTIONS, motion_model.OPTIONS, measurement_model.OPTIONS,
                  landmark_init.OPTIONS, timeline.OPTIONS, lost_robot.OPTIONS)
#: name → default of every option (the node reads each as a ROS parameter).
DEFAULTS = OPTIONS.defaults()
#: The pipeline's counters, in the order ``/diagnostics`` shows them.
COUNTERS = ('odom', 'odom_stale', 'odom_non_finite', 'resets', 'frames', 'markers_stale',
            'markers_too_old', 'markers_unmatched', 'markers_non_finite', 'updates', 'gated',
            'refused', 'landmarks_added', 'candidates_dropped', 'misreads_suspected',
            'lost_robot_inflations')


def merge_params(params=None):
    """Defaults overridden by ``params`` (a dict), each checked; unknown keys raise
    ValueError."""
    return OPTIONS.merge(params)


class EkfSlamPipeline(object):
    """ROS-free EKF-SLAM pipeline; see the module docstring.

    Parameters
    ----------
    params : dict, optional
        Overrides of :data:`DEFAULTS`.
    filter_classes : dict, optional
        ``{'TurtlebotVelocityEkf': cls, 'VelocityIntegrator': cls, 'TurtlebotEkfSlam': cls}``
        to run a student's classes instead of the package's.
    history : bool
        Record what the filter consumes (restarted by every reset) so that :meth:`smooth`
        can re-estimate the whole trajectory from all the data (memory grows with the run).
    """

    def __init__(self, params=None, filter_classes=None, history=False):
        self.params = merge_params(params)
        classes = {'TurtlebotVelocityEkf': TurtlebotVelocityEkf,
                   'VelocityIntegrator': VelocityIntegrator, 'TurtlebotEkfSlam': TurtlebotEkfSlam}
        classes.update(filter_classes or {})
        self._slam_cls = classes['TurtlebotEkfSlam']
        self.motion = motion_model.MotionModel(self.params, classes['TurtlebotVelocityEkf'],
                                               classes['VelocityIntegrator'])
        self.recorder = HistoryRecorder() if history else NoHistory()
        self.timeline = timeline.Timeline(self.params, self.motion, self.recorder)
        self.measurement = measurement_model.measurement_model(self.params)
        self.lost_robot = lost_robot.lost_robot_policy(self.params)
        self.initializer = landmark_init.LandmarkInitializer(self.params)
        self._counters = OrderedDict((k, 0) for k in COUNTERS)
        self._start_pose = [float(v) for v in self.params['initial_pose']]
        self.prior_map = OrderedDict()
        self.reset(count=False)

    # -- state ---------------------------------------------------------------------------
    def reset(self, count=True):
        """Back to the initial state: the prior map (or none), the initial pose."""
        p = self.params
        self.motion.reset()
        self.timeline.reset()
        self.initializer.reset()
        x0 = np.asarray(self._start_pose, dtype=float)
        P0 = np.diag(np.asarray(p['initial_pose_sigma'], dtype=float) ** 2)
        if self.prior_map:
            # a map from an earlier session: the robot somewhere near its initial pose
            P0 = np.diag(np.asarray(p['relocalization_sigma'], dtype=float) ** 2)
            x0, P0 = initial_state(x0, P0, self.prior_map)
        self.slam = self._slam_cls(x0.copy(), P0)
        self.recorder.restart(x0[:3], P0[:3, :3], OrderedDict(
            (int(i), (m, c)) for i, (m, c, _) in self.prior_map.items()))
        if hasattr(self.slam, 'gate_probability'):
            self.slam.gate_probability = float(p['gate_probability'])
        if hasattr(self.slam, 'first_estimate_jacobians'):
            self.slam.first_estimate_jacobians = bool(p['first_estimate_jacobians'])
        self.book = LandmarkBook(self.prior_map)
        if count:
            self._counters['resets'] += 1

    def set_prior_map(self, landmarks):
        """Start from a map saved by an earlier session (``{id: (mean (2,), cov (2, 2),
        observations)}``, see :mod:`map_file`): the filter restarts (now, and at every later
        reset) with these landmarks, uncorrelated, and the robot's initial pose uncertain by
        ``relocalization_sigma``, so the first sightings of known markers pull the pose onto
        the map (χ² gate permitting). Call it before the first message."""
        self.prior_map = normalize_prior(landmarks)
        self.reset(count=False)

    # -- odometry ------------------------------------------------------------------------
    def on_odom(self, stamp, twist, pose=None):
        """Process one odometry twist ``[vx, vy, w]`` at ``stamp`` (s).

        ``pose`` ``(x, y, yaw)``, the odometry's own pose, is used only by the first message
        (and the first after a reset) when ``initial_pose_from_odom`` is on: the filter then
        starts where the odometry starts. The pose afterwards refers to ``stamp +
        odom_delay`` (:meth:`odom_time`).

        Returns
        -------
        outcomes.OdomResult
            ``status`` (OK, FIRST, STALE, RESET or NON_FINITE) and ``applied``, the queued
            marker frames this message released.
        """
        twist = self.motion.scaled(twist)
        if not (np.all(np.isfinite(twist)) and math.isfinite(stamp)):
            self._counters['odom_non_finite'] += 1
            return OdomResult(Status.NON_FINITE, ())
        stamp = stamp + self.motion.delay
        status = self.timeline.odom_order(stamp)
        if status is Status.STALE:
            self._counters['odom_stale'] += 1
            return OdomResult(Status.STALE, ())
        if status is Status.RESET:
            self.reset()
        self._counters['odom'] += 1
        if self.timeline.t_odom is None:
            self._start(stamp, twist, pose)
            return OdomResult(status or Status.FIRST, ())
        self.timeline.advance(stamp, twist)
        applied = []
        frame = self.timeline.next_due()
        while frame is not None:
            applied.append(FrameResult(frame[0], self._process_frame(*frame)))
            frame = self.timeline.next_due()
        return OdomResult(status or Status.OK, tuple(applied))

    def _start(self, stamp, twist, pose):
        """The first odometry message (of the run, or after a reset)."""
        if pose is not None and self.params['initial_pose_from_odom']:
            self._start_pose = [float(v) for v in pose]
            self.reset(count=False)
        self.motion.start(twist)
        self.timeline.start(stamp)

    # -- markers -------------------------------------------------------------------------
    def on_markers(self, stamp, markers):
        """Process one frame of markers seen at ``stamp``.

        Parameters
        ----------
        stamp : float
            Image stamp (s).
        markers : sequence of (int, array (2,), array (2, 2))
            ``(id, [x, y] in base_link (m), covariance (m²))``; an empty frame still moves
            the SLAM filter forward.

        Returns
        -------
        outcomes.FrameResult
            ``stamp`` and ``status``: OK, QUEUED (newer than the odometry: applied by the
            :meth:`on_odom` that reaches it), STALE, TOO_OLD or NO_ODOM.
        """
        status = self.timeline.admit_frame(stamp)
        if status is Status.STALE:
            self._counters['markers_stale'] += 1
        elif status is Status.QUEUED:
            if self.timeline.queue(stamp, markers):
                self._counters['markers_unmatched'] += 1
        elif status is Status.OK:
            status = self._process_frame(stamp, markers)
        return FrameResult(stamp, status)

    def _process_frame(self, stamp, markers):
        if self.timeline.too_old(stamp):
            self._counters['markers_too_old'] += 1
            return Status.TOO_OLD
        self._counters['frames'] += 1
        inc = self.timeline.increment_to(stamp)
        self.slam.prediction(0.0, inc.get_x(), inc.get_P())
        self.initializer.frame()
        known, fresh, sightings = self._sightings(markers)
        inflation = self._update(*known)
        for mid, xy, R in fresh:
            self._candidate(stamp, mid, xy, R)
        self._counters['candidates_dropped'] += self.initializer.forget(stamp)
        self.recorder.add_frame(stamp, sightings, self.slam.get_x()[:3], inflation)
        return Status.OK

    def _sightings(self, markers):
        """``((ys, Rs, slots) of the known landmarks, [(id, y, R)] of the unknown ones,
        [(id, y, R)] of all)``; non-finite markers are counted and left out."""
        ys, Rs, ss, fresh, sightings = [], [], [], [], []
        for mid, xy, cov in markers:
            xy = np.asarray(xy, dtype=float).reshape(2)
            cov = np.asarray(cov, dtype=float).reshape(2, 2)
            if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(cov))):
                self._counters['markers_non_finite'] += 1
                continue
            R = self.measurement(cov, xy)
            sightings.append((int(mid), xy, R))
            if int(mid) in self.book:
                ys.append(xy)
                Rs.append(R)
                ss.append(self.book.slot(int(mid)))
            else:
                fresh.append((int(mid), xy, R))
        return (ys, Rs, ss), fresh, sightings

    def _update(self, ys, Rs, ss):
        """The gated batch update with the known landmarks; returns the covariance the
        lost-robot policy added to the robot block (3, 3)."""
        if not ys:
            return np.zeros((3, 3))
        decisions = self.slam.update_batch(ys, Rs, ss)
        decisions, inflation, tries = self.lost_robot.retry(self.slam, ys, Rs, ss, decisions)
        self._counters['lost_robot_inflations'] += tries
        for s, d in zip(ss, decisions):
            if d.accepted:
                self._counters['updates'] += 1
                self.book.observations[s] += 1
            elif getattr(d, 'reason', GATED) == GATED:
                self._counters['gated'] += 1
            else:
                self._counters['refused'] += 1
        return inflation

    def _candidate(self, stamp, mid, xy, R):
        """A sighting of an unmapped id: added by state augmentation once its sightings
        agree (:class:`landmark_init.LandmarkInitializer`)."""
        x = self.slam.get_x()
        world = se2_transform_point(x, xy)
        if self.initializer.near_mapped(world, x[3:]):
            self._counters['misreads_suspected'] += 1
            return
        if not self.initializer.offer(stamp, mid, world):
            return
        if self.slam.state_augmentation(xy, R) is None:
            self._counters['refused'] += 1
            return
        self.book.add(mid)
        self.initializer.accept(mid)
        self._counters['landmarks_added'] += 1

    # -- smoothing -----------------------------------------------------------------------
    def history_length(self):
        """Odometry pieces recorded (0 without ``history``)."""
        return len(self.recorder)

    def history_snapshot(self):
        """A copy of the history and of the map that later messages do not change (cheap),
        for :meth:`smooth` in another thread than the one feeding the filter; RuntimeError
        without ``history``."""
        return self.recorder.snapshot(), self.landmarks()

    def smooth(self, key_spacing=1.0, huber_k=None, max_rounds=20, snapshot=None):
        """The whole trajectory and map re-estimated from all the data so far.

        Needs ``history=True``. The problem is the filter's own (its increments, R, priors,
        ``gate_probability``); see :mod:`smoother`. ``key_spacing`` (s): the longest
        interval between two key poses; ``snapshot``: a :meth:`history_snapshot` (default:
        the history now). The filter itself is not changed.

        Returns
        -------
        smoother.SmoothedRun
            ``t``/``pose``/``cov`` at the filter's pose times (its :meth:`odom_time` after
            each odometry message), ``landmarks``, ``stats``.
        """
        history, landmarks = snapshot if snapshot is not None else self.history_snapshot()
        pb = build_problem(history, self.motion.new_integrator, self.motion.integrate_piece,
                           landmarks, key_spacing)
        kw = {} if huber_k is None else {'huber_k': float(huber_k)}
        sol = solve_smoothing(pb, float(self.params['gate_probability']),
                              max_rounds=max_rounds, **kw)
        return SmoothedRun(pb, sol)

    # -- outputs -------------------------------------------------------------------------
    def pose(self):
        """Current robot pose and covariance: the SLAM pose ⊕ the not-yet-applied increment.

        Returns
        -------
        (array (3,), array (3, 3))
            ``[x, y, yaw]`` in the map frame and its covariance (the increment's covariance
            propagated through the composition Jacobians).
        """
        x = self.slam.get_x()
        P = self.slam.get_P()
        inc = self.timeline.integrator.get_x()
        Pinc = self.timeline.integrator.get_P()
        ja, jb = se2_compose_jacobians(x[:3], inc)
        pose = se2_compose(x[:3], inc)
        cov = ja.dot(P[:3, :3]).dot(ja.T) + jb.dot(Pinc).dot(jb.T)
        return pose, 0.5 * (cov + cov.T)

    def odom_time(self):
        """Time (s) the last odometry message refers to (its stamp + ``odom_delay``), or None
        before any."""
        return self.timeline.t_odom

    def pose_time(self):
        """Time (s) :meth:`pose` refers to: the newest of the last odometry's and the last
        applied frame's stamps, or None before any odometry."""
        return self.timeline.t_integrated

    def velocity_estimate(self):
        """Filtered twist ``[vx, vy, w]`` and its covariance (3, 3)."""
        return self.motion.estimate()

    def landmarks(self):
        """``OrderedDict`` id → (mean (2,), covariance (2, 2)) of the mapped landmarks."""
        return self.book.entries(self.slam.get_x(), self.slam.get_P())

    def landmark_count(self):
        return len(self.book)

    def map_entries(self):
        """``{id: (mean, cov, observations)}`` of the current map (what :meth:`set_prior_map`
        takes back)."""
        return OrderedDict((mid, (m, c, self.book.observations[s])) for s, (mid, (m, c))
                           in enumerate(self.landmarks().items()))

    def counters(self):
        """``OrderedDict`` of every counter (a copy; names in :data:`COUNTERS`)."""
        return OrderedDict(self._counters)

    def option(self, name):
        """The value of one (merged) option."""
        return self.params[name]

    def measurement_covariance(self, cov, xy=None):
        """R (2, 2) of one sighting with the corrector's covariance ``cov`` at the
        base-frame position ``xy`` (:mod:`measurement_model`)."""
        return self.measurement(cov, xy)
