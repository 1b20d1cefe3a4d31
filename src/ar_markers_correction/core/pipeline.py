"""The thesis' ``RosFilter`` without ROS: velocity EKF → integrator → EKF-SLAM, on stamps.

``turtlebotEKF.py`` (the node) and the offline runner both drive this class; it knows no
rospy, so a bag can be replayed through it without a roscore and the result is the same.

Data flow (SPEC "EKF node")
---------------------------
* every odometry message (stamp ``t``, twist ``[vx, vy, w]``):
  the velocity filter predicts over ``dt = t - t_prev`` (capped at ``max_dt``) and is updated
  with the twist; the integrator then accumulates the increments
  ``[Δx, Δy, Δψ]`` with the filtered velocity as input and ``diag(P_velocity)`` as Q.
* every marker frame (stamp ``t_m``, markers in ``base_link``): a frame newer than the last
  odometry waits (``pending``) until the odometry reaches ``t_m`` — no extrapolation; then the
  SLAM filter predicts with the increments up to ``t_m`` exactly (odometry newer than the
  frame is kept for the next step) and their covariance, then every known landmark is updated (one batch
  call, each gated by χ²) and unknown ids go to a *candidate* list.
* landmark initialisation (the thesis' future work, §12): a new id is added to the map by
  state augmentation only after ``min_sightings`` sightings whose map positions lie within
  ``init_agreement`` metres of their median; the latest sighting is the one augmented (its
  correlation with the current robot pose is the one the filter must carry).

Process noise of the increments (a decision; the thesis' values do not work)
--------------------------------------------------------------------------
The integrator's prediction is ``P = A P Aᵀ + W Q Wᵀ`` with ``W = B·t/2`` (SPEC). The thesis
passes ``Q = diag(P_velocity)`` and restarts every window at ``P0 = 0.001·I``. Measured on a
seeded synthetic run (``test_ekf_pipeline``), that gives the SLAM filter a per-frame noise that
depends on the frame rate (0.001 per frame, whatever the motion) and nothing that grows with
the distance driven, so the filter is wrong in both directions and its map drifts. The reason:
the filtered velocity's error is correlated over the filter's time constant (~0.5 s), so
integrating it is not averaging it away; over a window its integral has about the covariance
of the integral of the raw twist. ``integrator_noise: twist`` (the default) therefore passes
``Q = diag(velocity_R)·(2/t)²``, so that ``W Q Wᵀ = B R Bᵀ``: the covariance of integrating
the measured twist, and ``integrator_P0`` is ~0. ``integrator_noise: thesis`` restores the
thesis' choice (with ``integrator_P0: 0.001``) for comparisons.

How much the velocity filter smooths (a decision, measured)
-----------------------------------------------------------
The twist noise of the Kobuki (and of odomNoise) is white per message, so smoothing it does
not make the integrated increments any better — the sum of the raw samples already is the
best displacement — it only adds lag, and the lag is a bias no covariance accounts for. With
the thesis' ``Q = 0.02·I`` the filter lags ~0.5 s: on the bundled ``cirs_real`` run the yaw is
0.15 rad behind at the first turn, the χ² gate then rejects every marker and the filter never
recovers (ATE 0.31 m, 744 of 970 markers gated). ``velocity_Q = 100`` (gain ≈ 0.9 at 50 Hz)
keeps the structure and removes the lag: ATE 0.021 m, no marker gated. ``velocity_R`` is the
injected noise (σv 0.07 m/s, σw 0.06 rad/s) and 0.01 m/s sideways for wheel slip (the Kobuki
cannot move sideways; its odometry says vy = 0).

Timing rules (what happens to messages out of order)
----------------------------------------------------
* odometry older than or equal to the last one: dropped and counted (``odom_stale``);
* a jump backwards by more than ``reset_jump`` seconds (a bag restarted, ``rosbag play -l``):
  the whole filter is reset to its initial state, counted as ``resets``;
* a marker frame older than the last processed frame (``markers_stale``) or older than the
  last odometry by more than ``max_marker_age`` (``markers_too_old``): dropped and counted.
  A frame slightly older than the last odometry is applied at the odometry time: the robot
  moved at most ``max_marker_age`` × v since, which the default keeps well below σ.

Motion-model options (all off by default; for odometry that is not the Kobuki's)
---------------------------------------------------------------------------------
Measured on the MRCLAM data (``mrclam``, ``config/mrclam.yaml``), where the odometry is the
COMMANDED velocity of an iRobot Create:

* ``odom_twist_hold``: ``'previous'`` (default) — a twist describes the interval that ends at
  its stamp (the Kobuki's measured odometry); ``'next'`` — a twist holds from its stamp until
  the next message (a command: over a 1 s gap in the commands the robot keeps doing what it
  was told before the gap, not what it is told after it).
* ``odom_delay`` (s): the twist of a message stamped ``t`` acts at ``t + odom_delay`` (the
  robot executes a command ~0.2 s after it is logged). Internally every odometry stamp is
  shifted, so :attr:`t_odom` and :meth:`pose` refer to the shifted time: the pose after a
  message stamped ``t`` is the pose at ``t + odom_delay`` (``t_odom``), a prediction through
  the commands already known. Marker frames wait until the shifted odometry reaches them.
* ``odom_twist_scale`` ``[sx, sy, sw]``: multiplies ``[vx, vy, w]`` of every message (the
  Create drives ~0.9× its commanded speed).
* ``integrator_noise: velocity``: the twist's error is white noise whose average over
  ``twist_noise_averaging`` = τ seconds has the std
  ``σ = twist_sigma_linear · |u| + twist_sigma_constant`` per axis, with
  ``|u| = [|vx|, |vx|, |w|]`` (the sideways σ grows with the forward speed: slip): a piece of
  ``dt`` then adds ``B diag(σ²) Bᵀ · τ / dt`` to the increment's covariance (its position
  variance grows like ``σ² τ dt``, independent of the message rate), i.e. the integrator
  gets ``Q = diag(σ²) · 4 τ / dt³`` (``W = B·dt/2``). ``integrator_Q_scale`` still applies.

Measurement covariance along the line of sight (off by default)
---------------------------------------------------------------
The corrector sends per-axis σ in ``base_link``, so R is diagonal there
(``measurement_cov_frame: base``). A range/bearing sensor's error is not: its range error
lies along the line of sight, its bearing error across it. ``measurement_cov_frame: ray``
reads the corrector's base-frame σx (the optical z, depth, of a camera looking along x) as
the σ along the line of sight from the base origin and σy (optical x) as the σ across it,
and rotates them by the sighting's bearing (:meth:`measurement_covariance`). Exact for a
camera at the base origin (MRCLAM); for a camera ahead of it the ray from the base origin
differs slightly from the camera's.

Lost-robot option (off by default)
----------------------------------
``lost_robot_inflation`` = α > 0: when every sighting of a frame with at least
``lost_robot_min_markers`` known landmarks fails the gate, the robot, not the landmarks, is
taken to be wrong (its covariance too small after a stretch of bad odometry: a slip, a
collision, a long turn without landmarks): ``α·P_rr`` is added to the robot block of P
(extra process noise, so P stays positive semi-definite) and the frame is tried again, up to
``lost_robot_max_tries`` times and never beyond the σ of ``lost_robot_max_sigma``
(``lost_robot_inflations``). A gross outlier of one landmark
does not trigger it as long as another landmark of the frame passes; two landmarks of the
same frame must both disagree with the map.

Every decision lands in :attr:`counters`; the node turns them into throttled log lines.
"""
import copy
import math
from collections import OrderedDict

import numpy as np

from ar_markers_correction.filters import TurtlebotEkfSlam, TurtlebotVelocityEkf, VelocityIntegrator
from ar_markers_correction.core.smoother import RunHistory, SmoothedRun, build_problem, solve as solve_smoothing
from ar_markers_correction.core.transforms import se2_compose, se2_compose_jacobians


DEFAULTS = OrderedDict([
    # velocity filter (state [vx, vy, w]); thesis: P0 = 0.05 I, Q = 0.02 I, R = 0.001 I
    ('velocity_P0', 0.05),              # initial variance, (m/s)^2 and (rad/s)^2
    ('velocity_Q', [100.0, 100.0, 100.0]),  # random-walk intensity of [vx, vy, w] (thesis: 0.02)
    ('velocity_R', [0.0049, 1e-4, 0.0036]),  # twist variance: σv 0.07, σvy 0.01, σw 0.06
    # integrator: x = [Δx, Δy, Δψ], thesis P0 = 0.001 I
    ('integrator_P0', 1e-8),            # thesis: 0.001 (see "Process noise" above)
    ('integrator_noise', 'twist'),      # 'twist' or 'thesis' (see "Process noise" above)
    ('integrator_Q_scale', 1.0),        # multiplies the integrator's Q
    # SLAM filter
    ('initial_pose', [0.0, 0.0, 0.0]),  # x (m), y (m), yaw (rad) in the map frame
    ('initial_pose_sigma', [1e-3, 1e-3, 1e-3]),  # std devs of the initial pose
    ('initial_pose_from_odom', True),   # start (and restart) at the first odometry pose
    ('relocalization_sigma', [0.3, 0.3, 0.2]),  # initial pose σ when starting on a saved map
    ('gate_probability', 0.99),         # χ² gate, 2 dof
    ('first_estimate_jacobians', False),  # FEJ-EKF (TurtlebotEkfSlam docstring); off: textbook
    ('measurement_sigma_floor', 0.02),  # m, lower bound of a marker's σx, σy (see config/)
    ('measurement_sigma_scale', 1.0),   # multiplies the corrector's σ (model mismatch margin)
    ('measurement_cov_frame', 'base'),  # 'base' | 'ray' (see measurement_covariance)
    ('min_sightings', 3),               # sightings before a new landmark enters the map
    ('init_agreement', 0.15),           # m, sightings must lie this close to their median
    ('candidate_timeout', 2.0),         # s, a candidate not seen for this long is forgotten
    # timing
    ('max_dt', 0.1),                    # s, cap of one odometry step (SPEC)
    ('reset_jump', 1.0),                # s, a jump backwards larger than this resets
    ('max_marker_age', 0.25),           # s, marker frames older than the last odom by more
    ('max_queued_frames', 30),          # frames waiting for their odometry (~2 s at 15 Hz)
    # motion-model options, default off (see "Motion-model options" above)
    ('odom_twist_hold', 'previous'),    # 'previous' (measured odometry) | 'next' (commands)
    ('odom_delay', 0.0),                # s, a twist stamped t acts at t + odom_delay
    ('odom_twist_scale', [1.0, 1.0, 1.0]),  # multiplies [vx, vy, w]
    ('twist_sigma_linear', [0.0, 0.0, 0.0]),  # integrator_noise 'velocity': σ per |vx|, |vx|, |w|
    ('twist_sigma_constant', [0.07, 0.01, 0.06]),  # ... + these (m/s, m/s, rad/s)
    ('twist_noise_averaging', 1.0),     # s, τ: σ is the std of the error averaged over τ
    # lost-robot option, default off (see "Lost-robot option" above)
    ('lost_robot_inflation', 0.0),      # α: P_rr += α P_rr when a whole frame is gated (0 = off)
    ('lost_robot_min_markers', 2),      # ... a frame of at least this many known landmarks
    ('lost_robot_max_tries', 5),        # ... inflations per frame at most
    ('lost_robot_max_sigma', [2.0, 1.0]),  # m, rad: ... never beyond these σ of x/y and yaw
])


def merge_params(params=None):
    """Defaults overridden by ``params`` (a dict); unknown keys raise ValueError."""
    out = OrderedDict(DEFAULTS)
    for k, v in (params or {}).items():
        if k not in out:
            raise ValueError('unknown EKF parameter %r (known: %s)' % (k, ', '.join(out)))
        out[k] = v
    return out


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
        Record what the filter consumes (:attr:`history`, a :class:`smoother.RunHistory`,
        restarted by every reset) so that :meth:`smooth` can re-estimate the whole
        trajectory from all the data. Memory grows with the run (~270 bytes per odometry
        message, ~600 per marker frame + ~300 per sighting).
    """

    def __init__(self, params=None, filter_classes=None, history=False):
        self.record_history = bool(history)
        self.history = None
        self.params = merge_params(params)
        if self.params['integrator_noise'] not in ('twist', 'thesis', 'velocity'):
            raise ValueError("integrator_noise must be 'twist', 'thesis' or 'velocity', got %r"
                             % (self.params['integrator_noise'],))
        if self.params['measurement_cov_frame'] not in ('base', 'ray'):
            raise ValueError("measurement_cov_frame must be 'base' or 'ray', got %r"
                             % (self.params['measurement_cov_frame'],))
        if self.params['odom_twist_hold'] not in ('previous', 'next'):
            raise ValueError("odom_twist_hold must be 'previous' or 'next', got %r"
                             % (self.params['odom_twist_hold'],))
        for key in ('odom_twist_scale', 'twist_sigma_linear', 'twist_sigma_constant'):
            if np.asarray(self.params[key], dtype=float).shape != (3,):
                raise ValueError('%s must be 3 numbers [vx, vy, w], got %r'
                                 % (key, self.params[key]))
        classes = {'TurtlebotVelocityEkf': TurtlebotVelocityEkf,
                   'VelocityIntegrator': VelocityIntegrator,
                   'TurtlebotEkfSlam': TurtlebotEkfSlam}
        classes.update(filter_classes or {})
        self._classes = classes
        self.counters = OrderedDict((k, 0) for k in (
            'odom', 'odom_stale', 'odom_non_finite', 'resets', 'frames', 'markers_stale',
            'markers_too_old', 'markers_unmatched', 'markers_non_finite', 'updates', 'gated', 'refused',
            'landmarks_added', 'candidates_dropped', 'lost_robot_inflations'))
        self.prior_map = None
        self.reset(count=False)

    # -- state ---------------------------------------------------------------------------
    def reset(self, count=True):
        """Back to the initial state (empty map, initial pose)."""
        p = self.params
        C = self._classes
        self.velocity = C['TurtlebotVelocityEkf'](np.zeros(3), np.eye(3) * float(p['velocity_P0']))
        self.integrator = self._new_integrator()   # increments since the last SLAM step
        self.committed = self._new_integrator()    # ... of the pieces no frame can need
        self.segments = []                         # (start, end, velocity, extra) since
        x0 = np.asarray(p['initial_pose'], dtype=float)
        P0 = np.diag(np.asarray(p['initial_pose_sigma'], dtype=float) ** 2)
        prior = self.prior_map or OrderedDict()
        if prior:
            # a map from an earlier session: the landmarks as they were (mutually
            # uncorrelated; their own covariances), the robot somewhere near its initial pose
            P0 = np.diag(np.asarray(p['relocalization_sigma'], dtype=float) ** 2)
            x0 = np.concatenate([x0] + [np.asarray(m, dtype=float) for m, _, _ in prior.values()])
            blocks = [P0] + [np.asarray(c, dtype=float) for _, c, _ in prior.values()]
            P0 = np.zeros((len(x0), len(x0)))
            i = 0
            for b in blocks:
                P0[i:i + len(b), i:i + len(b)] = b
                i += len(b)
        self.slam = C['TurtlebotEkfSlam'](x0.copy(), P0)
        if self.record_history:
            self.history = RunHistory(x0[:3], P0[:3, :3], OrderedDict(
                (int(i), (m, c)) for i, (m, c, _) in prior.items()))
        if hasattr(self.slam, 'gate_probability'):
            self.slam.gate_probability = float(p['gate_probability'])
        if hasattr(self.slam, 'first_estimate_jacobians'):
            self.slam.first_estimate_jacobians = bool(p['first_estimate_jacobians'])
        self.ids = [int(i) for i in prior]  # landmark index -> marker id
        self.index = dict((mid, s) for s, mid in enumerate(self.ids))  # id -> landmark index
        self.observations = [int(n) for _, _, n in prior.values()]  # index -> accepted updates
        self.rejections = [0] * len(self.ids)  # landmark index -> consecutive gated sightings
        self.candidates = {}              # id -> list of (stamp, map xy)
        self.t_odom = None                # stamp of the last odometry processed
        self.t_integrated = None          # stamp up to which the integrator has integrated
        self.t_frame = None               # stamp of the last marker frame received
        self.pending = []                 # frames newer than the odometry: (stamp, markers)
        self.frames_applied = []          # (stamp, status) of queued frames the last odom applied
        self.last_decisions = []
        if count:
            self.counters['resets'] += 1

    def set_prior_map(self, landmarks):
        """Start from a map saved by an earlier session (see :mod:`map_file`).

        ``landmarks``: ``{id: (mean (2,), cov (2, 2), observations)}``. The filter restarts
        (now, and at every later reset) with these landmarks in its state, uncorrelated with
        each other and with the robot, and the robot's initial pose uncertain by
        ``relocalization_sigma``, so the first sightings of known markers pull the pose onto
        the map (χ² gate permitting). Call it before the first message.
        """
        self.prior_map = OrderedDict(
            (int(mid), (np.asarray(m, dtype=float).reshape(2), np.asarray(c, dtype=float)
                        .reshape(2, 2), int(n))) for mid, (m, c, n) in landmarks.items())
        self.reset(count=False)

    def map_entries(self):
        """``{id: (mean, cov, observations)}`` of the current map (what :meth:`set_prior_map`
        takes back)."""
        return OrderedDict((mid, (m, c, self.observations[s])) for s, (mid, (m, c))
                           in enumerate(self.landmarks().items()))

    # -- odometry ------------------------------------------------------------------------
    def on_odom(self, stamp, twist, pose=None):
        """Process one odometry twist ``[vx, vy, w]`` at ``stamp`` (s).

        ``pose`` ``(x, y, yaw)``, the odometry's own pose, is used only by the first message
        (and the first after a reset) when ``initial_pose_from_odom`` is on: the filter then
        starts where the odometry starts (0 on a Kobuki; mid-run in a simulator or a bag).

        Returns
        -------
        str
            'ok', 'first', 'stale', 'reset' or 'non_finite'.
        """
        self.frames_applied = []
        twist = np.asarray(twist, dtype=float) * np.asarray(self.params['odom_twist_scale'],
                                                            dtype=float)
        if not (np.all(np.isfinite(twist)) and math.isfinite(stamp)):
            self.counters['odom_non_finite'] += 1
            return 'non_finite'
        stamp = stamp + float(self.params['odom_delay'])
        status = 'ok'
        if self.t_odom is not None and stamp <= self.t_odom:
            if self.t_odom - stamp > float(self.params['reset_jump']):
                self.reset()
                status = 'reset'
            else:
                self.counters['odom_stale'] += 1
                return 'stale'
        self.counters['odom'] += 1
        if self.t_odom is None:
            if pose is not None and self.params['initial_pose_from_odom']:
                self.params['initial_pose'] = [float(v) for v in pose]
                self.reset(count=False)
            self.velocity.update(twist, np.diag(self.params['velocity_R']))
            self.t_odom = self.t_integrated = stamp
            return 'first' if status == 'ok' else status
        dt = min(stamp - self.t_odom, float(self.params['max_dt']))
        self.velocity.prediction(dt, None, np.diag(self.params['velocity_Q']))
        if self.params['odom_twist_hold'] == 'next':
            self._integrate(stamp)    # the previous twist held up to this stamp
            self.velocity.update(twist, np.diag(self.params['velocity_R']))
        else:
            self.velocity.update(twist, np.diag(self.params['velocity_R']))
            self._integrate(stamp)
        self.t_odom = stamp
        while self.pending and self.pending[0][0] <= stamp:
            frame = self.pending.pop(0)
            self.frames_applied.append((frame[0], self._process_frame(*frame)))
        return status

    def _integrate(self, stamp):
        """Integrate the filtered velocity from ``t_integrated`` to ``stamp``.

        The piece is also kept in :attr:`segments` (start, end, velocity, extra: see
        :meth:`_piece_extra`, what the piece's noise depends on, as it was) so that a marker
        frame stamped inside it can later be applied at its own stamp (see
        :meth:`_predict_slam_to`). Pieces older than ``max_marker_age`` behind the newest
        odometry can no longer be needed and are folded into :attr:`committed`.
        """
        if self.t_integrated is None or stamp <= self.t_integrated:
            return
        seg = (self.t_integrated, stamp, self.velocity.get_x(), self._piece_extra())
        self._integrate_piece(self.integrator, *seg)
        self.segments.append(seg)
        if self.history is not None:
            self.history.add_piece(*seg)
        self.t_integrated = stamp
        horizon = stamp - float(self.params['max_marker_age'])
        while self.segments and self.segments[0][1] < horizon:
            self._integrate_piece(self.committed, *self.segments.pop(0))

    def _piece_extra(self):
        """What :meth:`_integrate_piece` reads from the filter's state besides the piece
        (the velocity filter's variances for ``integrator_noise: thesis``), for the history."""
        if self.params['integrator_noise'] == 'thesis':
            return np.diag(self.velocity.get_P()).copy()
        return None

    def _integrate_piece(self, integ, a, b, v, extra=None):
        """Integrate the twist ``v`` from ``a`` to ``b`` into ``integ`` (``extra``: the
        recorded :meth:`_piece_extra`; None = the filter's current state)."""
        dt = min(b - a, float(self.params['max_dt']))
        if dt <= 0.0:
            return
        if self.params['integrator_noise'] == 'thesis':
            Q = np.diag(np.diag(self.velocity.get_P()) if extra is None else extra)
        elif self.params['integrator_noise'] == 'velocity':
            Q = np.diag(self.twist_sigma(v) ** 2) * (
                4.0 * float(self.params['twist_noise_averaging']) / dt ** 3)
        else:
            Q = np.diag(self.params['velocity_R']) * (2.0 / dt) ** 2
        integ.prediction(dt, v, Q * float(self.params['integrator_Q_scale']))

    def twist_sigma(self, v):
        """σ of the twist ``v = [vx, vy, w]`` for ``integrator_noise: velocity`` (3,):
        ``twist_sigma_linear · [|vx|, |vx|, |w|] + twist_sigma_constant``."""
        v = np.asarray(v, dtype=float)
        mag = np.abs([v[0], v[0], v[2]])
        return (np.asarray(self.params['twist_sigma_linear'], dtype=float) * mag
                + np.asarray(self.params['twist_sigma_constant'], dtype=float))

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
        str
            'ok', 'queued' (newer than the odometry: applied by the :meth:`on_odom` that
            reaches its stamp; see :attr:`frames_applied`), 'stale', 'too_old', 'no_odom'.
        """
        if self.t_frame is not None and stamp < self.t_frame:
            self.counters['markers_stale'] += 1
            return 'stale'
        if self.t_odom is None:
            return 'no_odom'
        self.t_frame = stamp
        if stamp > self.t_odom:
            # the odometry up to the image has not arrived yet: wait for it
            self.pending.append((stamp, markers))
            if len(self.pending) > int(self.params['max_queued_frames']):
                self.pending.pop(0)
                self.counters['markers_unmatched'] += 1
            return 'queued'
        return self._process_frame(stamp, markers)

    def _process_frame(self, stamp, markers):
        if self.t_odom - stamp > float(self.params['max_marker_age']) or (
                self.segments and stamp < self.segments[0][0]):
            self.counters['markers_too_old'] += 1
            return 'too_old'
        self.counters['frames'] += 1
        self._predict_slam_to(stamp)
        self._apply(stamp, markers)
        if self.history is not None:
            self.history.add_frame(stamp, self._sightings, self.slam.get_x()[:3],
                                   self._inflation)
        return 'ok'

    def _predict_slam_to(self, stamp):
        """Move the SLAM filter to ``stamp`` with the increments up to it, exactly.

        Odometry newer than the frame (it arrived first: the corrector's latency) is
        integrated again, from ``stamp`` on, into the fresh integrator, so nothing is
        counted twice or lost.
        """
        upto = copy.deepcopy(self.committed)
        rest = self._new_integrator()
        kept = []
        for a, b, v, extra in self.segments:
            if a < stamp:
                self._integrate_piece(upto, a, min(b, stamp), v, extra)
            if b > stamp:
                self._integrate_piece(rest, max(a, stamp), b, v, extra)
                kept.append((max(a, stamp), b, v, extra))
        self.slam.prediction(0.0, upto.get_x(), upto.get_P())
        self.integrator = rest
        self.committed = self._new_integrator()
        self.segments = kept

    def _new_integrator(self):
        """A fresh integrator (x = 0, P = integrator_P0 · I), the thesis' reset."""
        integ = self._classes['VelocityIntegrator']()
        integ.P = np.eye(3) * float(self.params['integrator_P0'])
        return integ

    def measurement_covariance(self, cov, xy=None):
        """R of one marker: the corrector's covariance scaled, with a floor on each σ.

        With ``measurement_cov_frame: ray`` and the marker's base-frame position ``xy``, the
        (floored) variances ``cov[0, 0]``, ``cov[1, 1]`` are taken along and across the line
        of sight and rotated by its bearing ``b = atan2(y, x)``:
        ``R = Rot(b) diag(cov[0, 0], cov[1, 1]) Rot(b)ᵀ``.
        """
        p = self.params
        cov = np.asarray(cov, dtype=float) * float(p['measurement_sigma_scale']) ** 2
        floor = float(p['measurement_sigma_floor']) ** 2
        cov = 0.5 * (cov + cov.T)
        cov = cov + np.diag(np.maximum(floor - np.diag(cov), 0.0))
        if p['measurement_cov_frame'] == 'ray' and xy is not None:
            b = math.atan2(float(xy[1]), float(xy[0]))
            c, s = math.cos(b), math.sin(b)
            rot = np.array([[c, -s], [s, c]])
            cov = rot.dot(np.diag(np.diag(cov))).dot(rot.T)
            cov = 0.5 * (cov + cov.T)
        return cov

    def _apply(self, stamp, markers):
        ys, Rs, ss = [], [], []
        fresh = []
        self._sightings = []
        for mid, xy, cov in markers:
            xy = np.asarray(xy, dtype=float).reshape(2)
            cov = np.asarray(cov, dtype=float).reshape(2, 2)
            if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(cov))):
                self.counters['markers_non_finite'] += 1
                continue
            R = self.measurement_covariance(cov, xy)
            self._sightings.append((int(mid), xy, R))
            if int(mid) in self.index:
                ys.append(xy); Rs.append(R); ss.append(self.index[int(mid)])
            else:
                fresh.append((int(mid), xy, R))
        self.last_decisions = []
        self._inflation = np.zeros((3, 3))
        if ys:
            decisions = self.slam.update_batch(ys, Rs, ss)
            decisions = self._lost_robot_retry(ys, Rs, ss, decisions)
            for s, d in zip(ss, decisions):
                self.last_decisions.append((self.ids[s], d))
                if d.accepted:
                    self.counters['updates'] += 1
                    self.observations[s] += 1
                elif getattr(d, 'reason', 'gated') == 'gated':
                    self.counters['gated'] += 1
                else:
                    self.counters['refused'] += 1
        for mid, xy, R in fresh:
            self._candidate(stamp, mid, xy, R)
        self._forget_candidates(stamp)

    def _candidate(self, stamp, mid, xy, R):
        x = self.slam.get_x()
        c, s = math.cos(x[2]), math.sin(x[2])
        world = np.array([x[0] + c * xy[0] - s * xy[1], x[1] + s * xy[0] + c * xy[1]])
        seen = self.candidates.setdefault(mid, [])
        seen.append((stamp, world))
        need = max(1, int(self.params['min_sightings']))
        if len(seen) < need:
            return
        pts = np.array([w for _, w in seen[-need:]])
        med = np.median(pts, axis=0)
        if np.all(np.linalg.norm(pts - med, axis=1) <= float(self.params['init_agreement'])):
            s_new = self.slam.state_augmentation(xy, R)
            if s_new is None:
                self.counters['refused'] += 1
                return
            self.index[mid] = len(self.ids)
            self.ids.append(mid)
            self.observations.append(1)
            del self.candidates[mid]
            self.counters['landmarks_added'] += 1
        else:
            del seen[0]   # the oldest sighting leaves; the next one gets its chance

    def _lost_robot_retry(self, ys, Rs, ss, decisions):
        """``lost_robot_inflation``: when every sighting of a frame (at least
        ``lost_robot_min_markers`` of them) fails the gate, add ``α·P_rr`` to the robot
        block of P (extra process noise: P stays positive semi-definite) and try the frame
        again, at most ``lost_robot_max_tries`` times and while the robot's σ stays within
        ``lost_robot_max_sigma``; the last decisions are returned."""
        alpha = float(self.params['lost_robot_inflation'])
        if alpha <= 0.0 or len(ys) < int(self.params['lost_robot_min_markers']):
            return decisions
        for _ in range(int(self.params['lost_robot_max_tries'])):
            if any(d.accepted for d in decisions) or not all(
                    getattr(d, 'reason', 'gated') == 'gated' for d in decisions):
                return decisions
            P = self.slam.get_P()
            cap = np.asarray(self.params['lost_robot_max_sigma'], dtype=float)
            if (math.sqrt(max(P[0, 0], P[1, 1])) * (1.0 + alpha) ** 0.5 > cap[0]
                    or math.sqrt(P[2, 2]) * (1.0 + alpha) ** 0.5 > cap[1]):
                return decisions
            self._inflation = self._inflation + alpha * P[:3, :3]
            P[:3, :3] += alpha * P[:3, :3]
            self.slam.P = P
            self.counters['lost_robot_inflations'] += 1
            decisions = self.slam.update_batch(ys, Rs, ss)
        return decisions

    def _forget_candidates(self, stamp):
        timeout = float(self.params['candidate_timeout'])
        for mid in list(self.candidates):
            if stamp - self.candidates[mid][-1][0] > timeout:
                del self.candidates[mid]
                self.counters['candidates_dropped'] += 1

    # -- smoothing -----------------------------------------------------------------------
    def history_snapshot(self):
        """A copy of :attr:`history` and of the map that later messages do not change
        (cheap: the recorded items are never modified), for :meth:`smooth` in another
        thread than the one feeding the filter."""
        if self.history is None:
            raise RuntimeError('smoothing needs EkfSlamPipeline(..., history=True)')
        return self.history.snapshot(), self.landmarks()

    def smooth(self, key_spacing=1.0, huber_k=None, max_rounds=20, snapshot=None):
        """The whole trajectory and map re-estimated from all the data so far.

        Needs ``history=True``. The problem is the filter's own (its increments, R, priors,
        ``gate_probability``); see :mod:`smoother`. ``key_spacing`` (s): the longest
        interval between two key poses; ``snapshot``: a :meth:`history_snapshot` (default:
        the history now). The filter itself is not changed.

        Returns
        -------
        smoother.SmoothedRun
            ``t``/``pose``/``cov`` at the filter's pose times (its ``t_odom`` after each
            odometry message), ``landmarks``, ``stats``.
        """
        history, landmarks = snapshot if snapshot is not None else self.history_snapshot()
        pb = build_problem(history, self._new_integrator, self._integrate_piece, landmarks,
                           key_spacing)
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
        inc = self.integrator.get_x()
        Pinc = self.integrator.get_P()
        ja, jb = se2_compose_jacobians(x[:3], inc)
        pose = se2_compose(x[:3], inc)
        cov = ja.dot(P[:3, :3]).dot(ja.T) + jb.dot(Pinc).dot(jb.T)
        return pose, 0.5 * (cov + cov.T)

    def velocity_estimate(self):
        """Filtered twist ``[vx, vy, w]`` and its covariance (3, 3)."""
        return self.velocity.get_x(), self.velocity.get_P()

    def landmarks(self):
        """``OrderedDict`` id → (mean (2,), covariance (2, 2)) of the mapped landmarks."""
        x = self.slam.get_x()
        P = self.slam.get_P()
        out = OrderedDict()
        for s, mid in enumerate(self.ids):
            i = 3 + 2 * s
            out[mid] = (x[i:i + 2].copy(), P[i:i + 2, i:i + 2].copy())
        return out
