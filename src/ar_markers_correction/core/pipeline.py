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
  :mod:`landmark_init`;
* a frame older than one already applied (but within ``max_marker_age`` of the odometry) is
  applied at its own stamp by re-filtering from the state saved before the newer frames
  (:mod:`rewind`): the result is the in-order run's.

Every message gets a :class:`outcomes.Status`; every drop and decision is counted
(:meth:`EkfSlamPipeline.counters`). The choices behind the defaults and the figures measured
for them: ``docs/decisions.md``.
"""
import math
from collections import OrderedDict

import numpy as np

from ar_markers_correction.filters import TurtlebotEkfSlam, TurtlebotVelocityEkf, VelocityIntegrator
from ar_markers_correction.filters.ekf import GATED, ExtendedKalmanFilter
from ar_markers_correction.filters.float_state import floats_of, own_hooks
from ar_markers_correction.filters.invariant_slam import InvariantEkfSlam
from ar_markers_correction.core import (landmark_init, localization, lost_robot,
                                        measurement_model, motion_model, plausibility, rewind,
                                        timeline)
from ar_markers_correction.core.history import HistoryRecorder, NoHistory
from ar_markers_correction.core.landmark_map import LandmarkBook, initial_state, normalize_prior
from ar_markers_correction.core.options import OptionTable, combine, option
from ar_markers_correction.core.outcomes import FrameResult, OdomResult, Status
from ar_markers_correction.core.smoother import SmoothedRun, solve as solve_smoothing
from ar_markers_correction.core.smoother_problem import build_problem
from ar_markers_correction.core.transforms import se2_compose_covariance, se2_transform_point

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
    option('refilter_late_frames', True,
           'a frame older than one already applied is applied at its own stamp by '
           're-filtering from the saved state (off: dropped as markers_stale)', group='EKF-SLAM'),
    option('slam_filter', 'textbook',
           'textbook: the EKF-SLAM of filters/slam.py; fej: its First-Estimates Jacobians; '
           'invariant: the right-invariant EKF of filters/invariant_slam.py',
           choices=('textbook', 'fej', 'invariant'), group='EKF-SLAM'),
    option('frame_update', 'sequential',
           "sequential: a frame's sightings applied one after the other, each linearised "
           'and gated at the state the previous one left; joint: all gated at the state '
           'before the frame and applied in one stacked update (filters/joint_update.py: '
           'about 4x cheaper with 50 landmarks in view; slam_filter textbook or fej)',
           choices=('sequential', 'joint'), group='EKF-SLAM'),
    option('first_estimate_jacobians', False,
           'old name of slam_filter: fej (true selects fej whatever slam_filter says)',
           group='EKF-SLAM', experimental=True),
])
#: The EKF-SLAM class of each ``slam_filter``.
SLAM_FILTERS = {'textbook': TurtlebotEkfSlam, 'fej': TurtlebotEkfSlam,
                'invariant': InvariantEkfSlam}


def slam_filter(params):
    """The ``slam_filter`` of merged ``params`` (``first_estimate_jacobians``: ``'fej'``)."""
    return 'fej' if params['first_estimate_jacobians'] else params['slam_filter']


#: Every option of the pipeline, grouped by component.
OPTIONS = combine('EKF', SLAM_OPTIONS, motion_model.OPTIONS, measurement_model.OPTIONS,
                  landmark_init.OPTIONS, timeline.OPTIONS, lost_robot.OPTIONS,
                  plausibility.ODOM_OPTIONS, plausibility.FRAME_OPTIONS, localization.OPTIONS)
#: name → default of every option (the node reads each as a ROS parameter).
DEFAULTS = OPTIONS.defaults()
#: The pipeline's counters, in the order ``/diagnostics`` shows them.
COUNTERS = ('odom', 'odom_stale', 'odom_non_finite', 'resets', 'frames', 'markers_stale',
            'markers_too_old', 'markers_unmatched', 'markers_non_finite', 'updates', 'gated',
            'refused', 'landmarks_added', 'candidates_dropped', 'misreads_suspected',
            'lost_robot_inflations',
            'odom_implausible', 'odom_zero_stamp', 'odom_future', 'odom_bad_origin',
            'markers_zero_stamp', 'markers_future', 'markers_implausible', 'markers_cut',
            'markers_refiltered') + localization.COUNTERS
#: The counters a marker frame's application changes (saved and restored with the filter
#: state when late frames are re-filtered, so that they count as in the in-order run).
STEP_COUNTERS = ('frames', 'markers_non_finite', 'markers_implausible', 'updates', 'gated',
                 'refused', 'landmarks_added', 'candidates_dropped', 'misreads_suspected',
                 'lost_robot_inflations') + localization.COUNTERS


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
        if self.params['frame_update'] == 'joint' and slam_filter(self.params) == 'invariant':
            raise ValueError('frame_update joint needs slam_filter textbook or fej (the '
                             'invariant filter updates a frame sequentially)')
        classes = {'TurtlebotVelocityEkf': TurtlebotVelocityEkf,
                   'VelocityIntegrator': VelocityIntegrator,
                   'TurtlebotEkfSlam': SLAM_FILTERS[slam_filter(self.params)]}
        classes.update(filter_classes or {})
        self._slam_cls = classes['TurtlebotEkfSlam']
        self.motion = motion_model.MotionModel(self.params, classes['TurtlebotVelocityEkf'],
                                               classes['VelocityIntegrator'])
        self.recorder = HistoryRecorder() if history else NoHistory()
        self.timeline = timeline.Timeline(self.params, self.motion, self.recorder)
        self.measurement = measurement_model.measurement_model(self.params)
        self.lost_robot = lost_robot.lost_robot_policy(self.params)
        self.initializer = landmark_init.LandmarkInitializer(self.params)
        self.odom_limits = plausibility.OdometryLimits(self.params)
        self.odom_stamps = plausibility.StampGuard(self.params['max_stamp_jump'],
                                                   self.params['future_confirmations'])
        self.sighting_limits = plausibility.SightingLimits(self.params)
        self._counters = OrderedDict((k, 0) for k in COUNTERS)
        self._step_counters = OrderedDict((k, 0) for k in STEP_COUNTERS)
        self.frame_history = rewind.FrameHistory(self.params['max_marker_age'])
        self._start_pose = [float(v) for v in self.params['initial_pose']]
        self.prior_map = OrderedDict()
        self.prior_joint = None       # (2n, 2n) joint covariance of the prior map, or None
        self.localizer = None         # mode localization: a localization.MapLocalizer
        self._pending_pose = None     # a set_pose before the first odometry
        self.reset(count=False)

    # -- state ---------------------------------------------------------------------------
    def reset(self, count=True):
        """Back to the initial state: the prior map (or none), the initial pose."""
        p = self.params
        self.motion.reset()
        self.timeline.reset()
        self.initializer.reset()
        self.frame_history.clear()
        if count:
            self._counters['resets'] += 1
        x0 = np.asarray(self._start_pose, dtype=float)
        P0 = np.diag(np.asarray(p['initial_pose_sigma'], dtype=float) ** 2)
        if p['mode'] == 'localization':
            self._reset_localizer(x0, P0)
            return
        if self.prior_map:
            # a map from an earlier session: the robot somewhere near its initial pose
            P0 = np.diag(np.asarray(p['relocalization_sigma'], dtype=float) ** 2)
            x0, P0 = initial_state(x0, P0, self.prior_map, self.prior_joint)
        self.slam = self._slam_cls(x0.copy(), P0)
        self.recorder.restart(x0[:3], P0[:3, :3], OrderedDict(
            (int(i), (m, c)) for i, (m, c, _) in self.prior_map.items()))
        if hasattr(self.slam, 'gate_probability'):
            self.slam.gate_probability = float(p['gate_probability'])
        if hasattr(self.slam, 'first_estimate_jacobians'):
            self.slam.first_estimate_jacobians = slam_filter(p) == 'fej'
        if hasattr(self.slam, 'frame_update'):
            self.slam.frame_update = p['frame_update']
        self.book = LandmarkBook(self.prior_map)

    def _reset_localizer(self, x0, P0):
        """``mode: localization``: the map fixed, the robot lost (or tentative at ``x0``)."""
        self.slam = None
        self.book = LandmarkBook(self.prior_map)
        self.localizer = localization.MapLocalizer(
            self.params, localization.considered_map(self.prior_map, self.prior_joint),
            self._step_counters)
        if self.params['localization_start'] == 'initial_pose':
            self.localizer.set_pose(x0, P0)

    def set_prior_map(self, landmarks, joint=None):
        """Start from a map saved by an earlier session (``{id: (mean (2,), cov (2, 2),
        observations)}``, see :mod:`map_file`; ``joint``: their joint covariance (2n, 2n) in
        that order, or None for uncorrelated landmarks). Call it before the first message.

        ``mode: slam``: the filter restarts (now, and at every later reset) with these
        landmarks and the robot's initial pose uncertain by ``relocalization_sigma``, so the
        first sightings of known markers pull the pose onto the map (χ² gate permitting).
        ``mode: localization``: the map of the :class:`localization.MapLocalizer`."""
        self.prior_map = normalize_prior(landmarks)
        self.prior_joint = None
        if joint is not None:
            joint = np.asarray(joint, dtype=float)
            if joint.shape != (2 * len(self.prior_map),) * 2:
                raise ValueError('joint covariance of shape %s for %d landmarks'
                                 % (joint.shape, len(self.prior_map)))
            self.prior_joint = 0.5 * (joint + joint.T)
        self.reset(count=False)

    def set_pose(self, pose, cov):
        """The robot is at ``pose`` (3,) with covariance ``cov`` (3, 3) now (at
        :meth:`pose_time`; before any odometry: where the odometry will start): ``/initialpose``.
        The map is kept; in SLAM the robot's correlations with it are dropped (the pose comes
        from outside), in localization mode the pose is tentative until the map confirms it."""
        pose = np.asarray(pose, dtype=float).reshape(3)
        cov = np.asarray(cov, dtype=float).reshape(3, 3)
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(cov))
                and np.all(np.linalg.eigvalsh(0.5 * (cov + cov.T)) > 0.0)):
            raise ValueError('set_pose: a finite pose and a positive definite covariance '
                             'are needed')
        cov = 0.5 * (cov + cov.T)
        if self.timeline.t_odom is None:
            self._pending_pose = (pose, cov)
            return
        self._step(self.timeline.t_integrated, (), camera=False)   # the filter up to now
        self.frame_history.clear()       # no frame may be applied before this pose
        if self.localizer is not None:
            self.localizer.set_pose(pose, cov, 'pose set from outside')
            return
        x, P = self.slam.get_x(), self.slam.get_P()
        x[:3] = pose
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        P[:3, :3] = cov
        self.slam.x, self.slam.P = x, P

    # -- odometry ------------------------------------------------------------------------
    def on_odom(self, stamp, twist, pose=None):
        """Process one odometry twist ``[vx, vy, w]`` at ``stamp`` (s).

        ``pose`` ``(x, y, yaw)``, the odometry's own pose, is used only by the first message
        (and the first after a reset) when ``initial_pose_from_odom`` is on: the filter then
        starts where the odometry starts. The pose afterwards refers to ``stamp +
        odom_delay`` (:meth:`odom_time`).

        A message is refused (counted, nothing changed) when it is implausible
        (:mod:`plausibility`): a twist beyond the robot's limits, a zero stamp after non-zero
        ones, a stamp too far ahead, a non-finite pose on a message that would become the
        origin (first, or a reset, with ``initial_pose_from_odom``).

        Returns
        -------
        outcomes.OdomResult
            ``status`` (OK, FIRST, STALE, RESET, NON_FINITE, IMPLAUSIBLE, ZERO_STAMP or
            FUTURE) and ``applied``, the queued marker frames this message released.
        """
        twist = self.motion.scaled(twist)
        if not (all(map(math.isfinite, twist.ravel().tolist())) and math.isfinite(stamp)):
            self._counters['odom_non_finite'] += 1
            return OdomResult(Status.NON_FINITE, ())
        stamp = stamp + self.motion.delay
        status = self._odom_refusal(stamp, twist, pose)
        if status is not None and not status.used:
            return OdomResult(status, ())
        self.odom_stamps.accepted()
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

    def _odom_refusal(self, stamp, twist, pose):
        """The refusal status of an odometry message (counted), :attr:`Status.RESET`, or
        None (use it)."""
        why = None
        last = self.timeline.t_odom
        if not self.odom_limits.twist_ok(twist):
            why = Status.IMPLAUSIBLE, 'odom_implausible'
        elif plausibility.StampGuard.zero_after_nonzero(stamp - self.motion.delay, last):
            why = Status.ZERO_STAMP, 'odom_zero_stamp'
        else:
            status = self.timeline.odom_order(stamp)
            if status is Status.STALE:
                why = Status.STALE, 'odom_stale'
            elif status is None and self.odom_stamps.check(stamp, last) is Status.FUTURE:
                why = Status.FUTURE, 'odom_future'
            elif ((last is None or status is Status.RESET) and self.params['initial_pose_from_odom']
                  and not plausibility.finite_pose(pose)):
                why = Status.NON_FINITE, 'odom_bad_origin'
            else:
                return status
        self._counters[why[1]] += 1
        return why[0]

    def _start(self, stamp, twist, pose):
        """The first odometry message (of the run, or after a reset)."""
        if pose is not None and self.params['initial_pose_from_odom']:
            self._start_pose = [float(v) for v in pose]
            self.reset(count=False)
        self.motion.start(twist)
        self.timeline.start(stamp)
        if self._pending_pose is not None:
            pending, self._pending_pose = self._pending_pose, None
            self.set_pose(*pending)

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
            :meth:`on_odom` that reaches it), STALE, TOO_OLD, NO_ODOM, ZERO_STAMP (after
            non-zero ones) or FUTURE (more than ``max_frame_lead`` ahead of the odometry).
            Beyond ``max_markers_per_frame`` markers are cut (``markers_cut``).
        """
        status = self._frame_refusal(stamp)
        if status is not None:
            return FrameResult(stamp, status)
        markers, cut = plausibility.cap(markers, self.params['max_markers_per_frame'])
        self._counters['markers_cut'] += cut
        status = self.timeline.admit_frame(stamp)
        if status is Status.STALE:
            status = self._late_frame(stamp, markers)
        elif status is Status.QUEUED:
            if self.timeline.queue(stamp, markers):
                self._counters['markers_unmatched'] += 1
        elif status is Status.OK:
            status = self._process_frame(stamp, markers)
        return FrameResult(stamp, status)

    def _frame_refusal(self, stamp):
        """ZERO_STAMP, FUTURE (both counted) or None for a frame stamped ``stamp``."""
        t_odom = self.timeline.t_odom
        if not math.isfinite(stamp):
            self._counters['markers_non_finite'] += 1
            return Status.NON_FINITE
        if plausibility.StampGuard.zero_after_nonzero(stamp, t_odom):
            self._counters['markers_zero_stamp'] += 1
            return Status.ZERO_STAMP
        if t_odom is not None and stamp - t_odom > float(self.params['max_frame_lead']):
            self._counters['markers_future'] += 1
            return Status.FUTURE
        return None

    def _process_frame(self, stamp, markers):
        if self.timeline.too_old(stamp):
            self._counters['markers_too_old'] += 1
            return Status.TOO_OLD
        self._apply(stamp, markers)
        return Status.OK

    def _apply(self, stamp, markers):
        """Apply one frame, the state before it saved for the late frames."""
        self.frame_history.prune(self.timeline.t_odom)
        self.frame_history.record(stamp, markers, self._save())
        self._step_counters['frames'] += 1
        self._step(stamp, markers)

    def _late_frame(self, stamp, markers):
        """A frame older than one already applied: re-filtered from the state before the
        newer frames (:mod:`rewind`; OK), else dropped (STALE with ``refilter_late_frames``
        off, TOO_OLD beyond the kept history)."""
        if not self.params['refilter_late_frames']:
            self._counters['markers_stale'] += 1
            return Status.STALE
        self.frame_history.prune(self.timeline.t_odom)
        found = None if self.timeline.t_odom - stamp > self.timeline.max_age else \
            self.frame_history.rewind(stamp)
        if found is None:
            self._counters['markers_too_old'] += 1
            return Status.TOO_OLD
        state, later = found
        self._restore(state)
        self._counters['markers_refiltered'] += 1
        for s, m in [(stamp, markers)] + later:
            self._apply(s, m)
        return Status.OK

    def _save(self):
        """What applying a frame changes, as it is now (:meth:`_restore` takes it back)."""
        counters = OrderedDict(self._step_counters)
        localizer = None if self.localizer is None else self.localizer.clone(counters)
        return (self.timeline.checkpoint(), rewind.clone(self.slam), self.book.clone(),
                self.initializer.clone(), localizer, counters, self.recorder.frame_count())

    def _restore(self, state):
        saved, self.slam, self.book, self.initializer, self.localizer, counters, n = state
        self.timeline.restore(saved)
        self._step_counters = counters
        self.recorder.truncate_frames(n)

    def _step(self, stamp, markers, camera=True):
        """Predict the filter to ``stamp`` and update it with ``markers`` (``camera``: a
        camera frame, which the new-landmark rules count; False for :meth:`set_pose`)."""
        inc = self.timeline.increment_to(stamp)
        if camera:
            self.initializer.frame()
        known, fresh, sightings = self._sightings(markers)
        if self.localizer is not None:
            self._count(self.localizer.on_frame(stamp, inc.get_x(), inc.get_P(), known))
            for mid, xy, R in fresh:
                self._unmapped(stamp, mid, xy, R)
            return
        self.slam.prediction(0.0, inc.get_x(), inc.get_P())
        inflation = self._update(known)
        for mid, xy, R in fresh:
            self._candidate(stamp, mid, xy, R)
        self._step_counters['candidates_dropped'] += self.initializer.forget(stamp)
        if self.recorder.enabled:
            self.recorder.add_frame(stamp, sightings, self.slam.get_x()[:3], inflation)

    def _sightings(self, markers):
        """``([(id, y, R)] of the known landmarks, ... of the unknown ones, ... of all)``;
        non-finite and implausible markers are counted and left out."""
        known, fresh, sightings = [], [], []
        known_map = self.book if self.localizer is None else self.localizer.map
        for mid, xy, cov in markers:
            xy = np.asarray(xy, dtype=float).reshape(2)
            cov = np.asarray(cov, dtype=float).reshape(2, 2)
            if not all(map(math.isfinite, xy.tolist() + cov.ravel().tolist())):
                self._step_counters['markers_non_finite'] += 1
                continue
            if not self.sighting_limits.ok(xy, cov):
                self._step_counters['markers_implausible'] += 1
                continue
            R = self.measurement(cov, xy)
            sightings.append((int(mid), xy, R))
            (known if int(mid) in known_map else fresh).append((int(mid), xy, R))
        return known, fresh, sightings

    def _update(self, known):
        """The gated batch update with the known landmarks ``[(id, y, R)]``; returns the
        covariance the lost-robot policy added to the robot block (3, 3)."""
        if not known:
            return np.zeros((3, 3))
        ys, Rs = [y for _, y, _ in known], [R for _, _, R in known]
        ss = [self.book.slot(mid) for mid, _, _ in known]
        decisions = self.slam.update_batch(ys, Rs, ss)
        decisions, inflation, tries = self.lost_robot.retry(self.slam, ys, Rs, ss, decisions)
        self._step_counters['lost_robot_inflations'] += tries
        for s, d in zip(ss, self._count(decisions)):
            if d.accepted:
                self.book.observations[s] += 1
        return inflation

    def _count(self, decisions):
        """Count the gate decisions (updates, gated, refused); returns them."""
        for d in decisions:
            if d.accepted:
                self._step_counters['updates'] += 1
            elif getattr(d, 'reason', GATED) == GATED:
                self._step_counters['gated'] += 1
            else:
                self._step_counters['refused'] += 1
        return decisions

    def _unmapped(self, stamp, mid, xy, R):
        """Localization mode: an id not in the map is ignored (counted), or added as a fixed
        landmark once its sightings agree (``localization_add_landmarks``)."""
        pose = self.localizer.robot()
        if not self.params['localization_add_landmarks'] or pose is None:
            self.localizer.counters['unmapped_ignored'] += 1
            return
        if self.initializer.offer(stamp, mid, se2_transform_point(pose[0], xy)) \
                and self.localizer.add_landmark(mid, xy, R):
            self.initializer.accept(mid)
            self._step_counters['landmarks_added'] += 1

    def _candidate(self, stamp, mid, xy, R):
        """A sighting of an unmapped id: added by state augmentation once its sightings
        agree (:class:`landmark_init.LandmarkInitializer`)."""
        x = self.slam.get_x()
        world = se2_transform_point(x, xy)
        if self.initializer.near_mapped(world, x[3:]):
            self._step_counters['misreads_suspected'] += 1
            return
        if not self.initializer.offer(stamp, mid, world):
            return
        if self.slam.state_augmentation(xy, R) is None:
            self._step_counters['refused'] += 1
            return
        self.book.add(mid)
        self.initializer.accept(mid)
        self._step_counters['landmarks_added'] += 1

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
        (array (3,), array (3, 3)) or None
            ``[x, y, yaw]`` in the map frame and its covariance (the increment's covariance
            propagated through the composition Jacobians); None in localization mode while
            the robot is not localized (:meth:`localized`).
        """
        out = self.pose_floats()
        return None if out is None else (np.array(out[0]), np.array(out[1]).reshape(3, 3))

    def pose_floats(self):
        """:meth:`pose` as tuples of Python floats (3, and 9 row-major), or None."""
        robot = self._robot()          # get_x / get_P: a student's filter may override them
        if robot is None:
            return None
        x, P = robot
        integ = self.timeline.integrator
        floats = floats_of(integ)
        return se2_compose_covariance(
            x, P, *(floats if floats is not None else (integ.get_x(), integ.get_P())))

    def _robot(self):
        """The filter's robot pose and covariance at its last step, or None (lost)."""
        if self.localizer is not None:
            return self.localizer.robot()
        slam = self.slam
        if own_hooks(type(slam), ExtendedKalmanFilter, ('get_x', 'get_P')):
            return slam.x[:3], slam.P[:3, :3]      # views, read at once by pose_floats
        return slam.get_x()[:3], slam.get_P()[:3, :3]

    def localized(self):
        """``(bool, reason)``: whether :meth:`pose` has a pose, and what it rests on or why
        there is none (always True in SLAM mode)."""
        if self.localizer is None:
            return True, 'slam'
        return self.localizer.localized(), '%s: %s' % (self.localizer.state,
                                                       self.localizer.reason())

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
        if self.localizer is not None:
            cmap = self.localizer.map
            return OrderedDict((mid, (cmap.mean(mid).copy(), cmap.marginal(mid)))
                               for mid in cmap.ids)
        return self.book.entries(self.slam.get_x(), self.slam.get_P())

    def landmark_count(self):
        return len(self.book) if self.localizer is None else len(self.localizer.map)

    def map_entries(self):
        """``{id: (mean, cov, observations)}`` of the current map (what :meth:`set_prior_map`
        takes back; in localization mode the observations are the saved map's)."""
        seen = dict(zip(self.book.ids, self.book.observations))
        return OrderedDict((mid, (m, c, seen.get(mid, 1)))
                           for mid, (m, c) in self.landmarks().items())

    def map_joint_covariance(self):
        """The joint covariance (2n, 2n) of the landmarks of :meth:`map_entries`, in their
        order (what a SLAM restart needs so as to lose no correlation)."""
        if self.localizer is not None:
            return self.localizer.map.C.copy()
        return self.slam.get_P()[3:, 3:]

    def counters(self):
        """``OrderedDict`` of every counter (a copy; names in :data:`COUNTERS`)."""
        return OrderedDict((k, v + self._step_counters.get(k, 0))
                           for k, v in self._counters.items())

    def option(self, name):
        """The value of one (merged) option."""
        return self.params[name]

    def measurement_covariance(self, cov, xy=None):
        """R (2, 2) of one sighting with the corrector's covariance ``cov`` at the
        base-frame position ``xy`` (:mod:`measurement_model`)."""
        return self.measurement(cov, xy)
