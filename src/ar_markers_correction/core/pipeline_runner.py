"""The whole robot pipeline without ROS: odomNoise → corrector → turtlebotEKF, event by event.

:class:`PipelineRunner` holds the three cores the nodes wrap (:class:`odom_noise.NoisyOdometry`,
:class:`corrector.MarkerCorrector` + :func:`corrector.transform_marker` with the static camera
mount, :class:`pipeline.EkfSlamPipeline`) and feeds them the way the nodes do. The offline
runner (:mod:`offline`, bags) and the seeded Monte-Carlo checks of the bundled runs
(:func:`run_simulation`, arrays straight from the simulator) both go through it, so what they
measure is what the nodes compute.

Events are processed in stamp order; at equal stamps odometry goes first (live, a frame
reaches the EKF after the corrector's latency).
"""
import math

import numpy as np

from ar_markers_correction.core.calibration_model import CalibrationModel
from ar_markers_correction.core.corrector import (DEFAULT_ACCEPTED_IDS, MarkerCorrector,
                                                  transform_marker)
from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.core import odom_noise
from ar_markers_correction.core.odom_noise import NoisyOdometry
from ar_markers_correction.core.transforms import rpy_matrix

#: corrector.launch's default camera mount, base_link → camera_aruco (static_transform_publisher
#: x y z yaw pitch roll).
MOUNT_DEFAULTS = {'cam_x': 0.10, 'cam_y': 0.0, 'cam_z': 0.20, 'cam_yaw': -math.pi / 2,
                  'cam_pitch': 0.0, 'cam_roll': -math.pi / 2}
#: The odomNoise options the runner takes (its seed is an argument of its own).
NOISE_DEFAULTS = dict((k, v) for k, v in odom_noise.OPTIONS.defaults().items() if k != 'seed')


def mount_transform(args=None):
    """(R, t) of base_link ← camera_aruco from static_transform_publisher's yaw/pitch/roll.

    ``R = Rz(yaw) · Ry(pitch) · Rx(roll)`` (tf's ZYX convention).
    """
    a = dict(MOUNT_DEFAULTS)
    a.update(args or {})
    R = rpy_matrix(a['cam_roll'], a['cam_pitch'], a['cam_yaw'])
    return R, np.array([a['cam_x'], a['cam_y'], a['cam_z']], dtype=float)


class PipelineRunner(object):
    """odomNoise → corrector → EKF-SLAM on plain values.

    Parameters
    ----------
    seed : int
        Seed of the odometry noise (``odomNoise``'s ``~seed``).
    ekf_params, noise_params : dict, optional
        Overrides of ``pipeline.DEFAULTS`` and of :data:`NOISE_DEFAULTS`.
    correction : bool
        The corrector's bias surfaces on (the corrector node's ``~correction``).
    calibration_file : str
        Calibration YAML ('' = the thesis' values).
    accepted_ids, max_range : corrector parameters.
    mount_args : dict, optional
        ``cam_*`` args of corrector.launch (default :data:`MOUNT_DEFAULTS`).
    noise : bool
        False: the EKF reads the odometry itself (corrector.launch ``noise:=false``).
    history : bool
        The EKF records its inputs for :meth:`pipeline.EkfSlamPipeline.smooth`.
    max_markers_per_frame, plausible_range : the corrector node's parameters.
    """

    def __init__(self, seed=1, ekf_params=None, noise_params=None, correction=True,
                 calibration_file='', accepted_ids=None, max_range=4.5, mount_args=None,
                 noise=True, filter_classes=None, history=False, max_markers_per_frame=100,
                 plausible_range=20.0):
        model = (CalibrationModel.from_yaml(calibration_file) if calibration_file
                 else CalibrationModel.thesis_default())
        if not correction:
            model = CalibrationModel.identity(model.polyX_dev, model.polyZ_dev, model.sigma_y,
                                              model.sigma_floor)
        self.corrector = MarkerCorrector(model, accepted_ids or DEFAULT_ACCEPTED_IDS, max_range,
                                         plausible_range)
        self.max_markers = int(max_markers_per_frame)
        self.markers_cut = 0
        self.R, self.t = mount_transform(mount_args)
        p = dict(NOISE_DEFAULTS)
        p.update(noise_params or {})
        self.noise_params = p
        self.noisy = NoisyOdometry(p['sigma_v'], p['sigma_w'], seed, p['max_dt'],
                                   p['reset_jump'], p['start_at_first_odom'],
                                   limits=p) if noise else None
        self.ekf = EkfSlamPipeline(ekf_params, filter_classes, history=history)

    def odom(self, stamp, v, w, pose):
        """One /odom message: returns ``(noisy, ekf_result)`` (an :class:`outcomes.OdomResult`,
        or the noise node's status when it dropped the message).

        ``noisy`` is None (message dropped by the noise node) or ``(pose (3,), cov (3, 3),
        v, w)``, what /odomNoise carries; without noise, the input itself with a zero cov.
        """
        if self.noisy is not None:
            status, step, npose, ncov = self.noisy.process(stamp, v, w, pose)
            if step is None:
                return None, status
            noisy = (npose, ncov, step.v, step.w)
        else:
            noisy = (np.asarray(pose, dtype=float), np.zeros((3, 3)), v, w)
        return noisy, self.ekf.on_odom(stamp, [noisy[2], 0.0, noisy[3]], noisy[0])

    def correct(self, detections):
        """Corrected markers of one image in base_link: list of CorrectedMarker (at most
        ``max_markers_per_frame`` of the accepted ids, the rest counted in
        :attr:`markers_cut`)."""
        detections = list(detections)
        keep, cut = self.corrector.select([d[0] for d in detections], self.max_markers)
        self.markers_cut += cut
        out = []
        for k in keep:
            accepted = self.corrector.process([detections[k]])
            if accepted:
                out.append(transform_marker(accepted[0], self.R, self.t)[0])
        return out

    def frame(self, stamp, corrected):
        """One /correctedPosition message (non-empty) into the EKF: its
        :class:`outcomes.FrameResult`."""
        markers = [(m.id, m.position[:2], np.diag(np.asarray(m.deviation[:2]) ** 2))
                   for m in corrected]
        return self.ekf.on_markers(stamp, markers)


def sim_events(sim):
    """Events of a :class:`simulator.SimRun` in stamp order (odometry first at equal stamps).

    ``('odom', t, (v, w), (x, y, yaw))`` and ``('frame', t, [(id, x, y, z), ...])``.
    """
    frames = list(sim.frames())
    fi = 0
    for k in range(len(sim.t)):
        t = float(sim.t[k])
        while fi < len(frames) and frames[fi][0] < t:
            yield ('frame',) + tuple(frames[fi])
            fi += 1
        yield ('odom', t, (float(sim.twist[k][0]), float(sim.twist[k][1])),
               tuple(float(c) for c in sim.pose[k]))
        while fi < len(frames) and frames[fi][0] == t:
            yield ('frame',) + tuple(frames[fi])
            fi += 1
    for f in frames[fi:]:
        yield ('frame',) + tuple(f)


def feed(runner, events):
    """Feed events (see :func:`sim_events`) to ``runner``.

    Yields ``(t, odometry pose, noisy)`` after each odometry message the EKF accepted
    (``noisy`` as :meth:`PipelineRunner.odom` returns it); frames go through the corrector.
    """
    for ev in events:
        if ev[0] == 'odom':
            _, t, (v, w), pose = ev
            noisy, result = runner.odom(t, v, w, pose)
            if noisy is not None and result.status.used:
                yield t, pose, noisy
        else:
            corrected = runner.correct(ev[2])
            if corrected:
                runner.frame(ev[1], corrected)


def run_simulation(sim, **kwargs):
    """Run a simulated run through :class:`PipelineRunner` (kwargs go to it).

    Returns
    -------
    dict
        ``t``, ``pose``, ``cov`` of the estimate after each odometry message, ``odom_pose``
        (the noisy odometry), ``truth`` (the true pose at those stamps), ``landmarks``,
        ``counters``.
    """
    runner = PipelineRunner(**kwargs)
    out = {'t': [], 'pose': [], 'cov': [], 'odom_pose': [], 'truth': []}
    for t, pose, noisy in feed(runner, sim_events(sim)):
        p, c = runner.ekf.pose()
        out['t'].append(t)
        out['pose'].append(p)
        out['cov'].append(c)
        out['odom_pose'].append(noisy[0])
        out['truth'].append(pose)
    res = dict((k, np.array(v)) for k, v in out.items())
    res['landmarks'] = runner.ekf.landmarks()
    res['counters'] = dict(runner.ekf.counters())
    return res


def ekf_inputs(sim, t0=0.0, **kwargs):
    """What the EKF of a simulated run reads (kwargs go to :class:`PipelineRunner`).

    Returns ``(odometry [(t, twist [vx, vy, w], pose (3,))], frames [(t, markers)])`` in
    stamp order, ``markers`` as :meth:`pipeline.EkfSlamPipeline.on_markers` takes them;
    stamps shifted by ``t0`` (a stamp of 0 is ROS's "not set").
    """
    runner = PipelineRunner(**kwargs)
    odom, frames = [], []
    for ev in sim_events(sim):
        if ev[0] == 'odom':
            _, t, (v, w), pose = ev
            noisy, _ = runner.odom(t, v, w, pose)
            if noisy is not None:
                odom.append((t + t0, [noisy[2], 0.0, noisy[3]], noisy[0]))
            continue
        corrected = runner.correct(ev[2])
        if corrected:
            frames.append((ev[1] + t0, [(m.id, m.position[:2],
                                         np.diag(np.asarray(m.deviation[:2]) ** 2))
                                        for m in corrected]))
    return odom, frames


def arrival_order(odom, frames, delays):
    """``[('odom', (t, twist, pose)) | ('frame', (t, markers))]`` in the order they arrive:
    odometry at its stamp, frame ``k`` at its stamp + ``delays[k]`` (s; after an odometry
    message of the same arrival time)."""
    events = [(t, 0, k, 'odom', (t, tw, p)) for k, (t, tw, p) in enumerate(odom)]
    events += [(t + float(d), 1, k, 'frame', (t, m))
               for k, ((t, m), d) in enumerate(zip(frames, delays))]
    return [(kind, msg) for _, _, _, kind, msg in sorted(events, key=lambda e: e[:3])]
