"""The simulated run of the practice, prepared for the EKF without ROS, and the pipeline over it.

:func:`practice_run` is the simulator's run through the odometry noise and the marker
corrector (what the nodes would feed the EKF); :func:`run_filters` runs the EKF-SLAM pipeline
over it, with the student's classes or the package's.
"""
import os
import time

import numpy as np

from ar_markers_correction.core.corrector import MarkerCorrector, transform_marker
from ar_markers_correction.core.odom_noise import NoisyOdometry
from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.evaluation.errors import ate
from ar_markers_correction.evaluation.grader.load import CLASS_NAMES, CheckTimeout
from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.paths import SOURCE_ROOT
from ar_markers_correction.sim.simulator import simulate
from ar_markers_correction.sim.world import load_world

#: Default simulated run of the grader: world, seed, length (s).
RUN_WORLD = 'cirs_real'
RUN_SEED = 1
RUN_DURATION = 30.0


class PracticeRun(object):
    """A simulated run prepared for the EKF: what the nodes would feed it, without ROS.

    Attributes
    ----------
    world : sim.world.World
    run : simulator.SimRun
        The simulator's output (true trajectory, raw detections).
    t : ndarray (N,)
        Odometry stamps, s.
    truth : ndarray (N, 3)
        True pose ``[x, y, yaw]`` at each stamp (``/odom`` of the thesis' experiments).
    odom_twist : ndarray (N, 3)
        Noisy twist ``[vx, vy, w]`` (``/odomNoise``, what the EKF reads).
    odom_pose : ndarray (N, 3)
        The noisy odometry integrated (``/odomNoise``'s pose, from the first true pose).
    frames : list of (float, list of (int, ndarray (2,), ndarray (2, 2)))
        Marker frames (stamp, ``[(id, [x, y] in base_link, covariance)]``) after the
        corrector (bias correction, σ model, camera mount), empty frames left out.
    marker_ids : ndarray (M,), marker_xy : ndarray (M, 2)
        The true map.
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def events(self):
        """``('odom', k)`` and ``('markers', j)`` in stamp order (odometry first on ties)."""
        items = [(self.t[k], 0, k, 'odom') for k in range(len(self.t))]
        items += [(f[0], 1, j, 'markers') for j, f in enumerate(self.frames)]
        items.sort()
        return [(kind, i) for _, _, i, kind in items]


def _world_path(world):
    if os.path.isfile(world):
        return world
    candidates = [os.path.join(SOURCE_ROOT, 'config', 'worlds', world + '.yaml')]
    try:
        import rospkg
        candidates.append(os.path.join(rospkg.RosPack().get_path('ar_markers_correction'),
                                       'config', 'worlds', world + '.yaml'))
    except Exception:  # noqa: B902 - no ROS, or the package is not on ROS_PACKAGE_PATH
        pass
    for c in candidates:
        if os.path.isfile(c):
            return os.path.normpath(c)
    raise ValueError('no world %r (a path, or the name of a file in config/worlds/)' % world)


_RUN_CACHE = {}


def practice_run(world=RUN_WORLD, seed=RUN_SEED, duration=RUN_DURATION):
    """Simulate ``world`` and prepare the EKF's input (cached per arguments).

    Parameters
    ----------
    world : str
        A world name of ``config/worlds`` (``'cirs_real'``, ``'gazebo_sim'``) or a path.
    seed : int
        Seed of the simulator (camera noise) and of the odometry noise.
    duration : float or None
        Seconds of the run; None: one lap.

    Returns
    -------
    PracticeRun
    """
    key = (world, int(seed), None if duration is None else float(duration))
    if key in _RUN_CACHE:
        return _RUN_CACHE[key]
    w = load_world(_world_path(world))
    run = simulate(w, seed=int(seed), duration=duration, laps=None if duration else 1)
    corrector = MarkerCorrector(accepted_ids=w.accepted_ids)
    R, tvec = run.camera_T[:3, :3], run.camera_T[:3, 3]
    frames = []
    for stamp, detections in run.frames():
        markers = []
        for m in corrector.process(detections):
            moved, cov = transform_marker(m, R, tvec)
            markers.append((m.id, np.asarray(moved.position[:2]), np.asarray(cov[:2, :2])))
        if markers:
            frames.append((stamp, markers))
    noisy = NoisyOdometry(seed=int(seed))
    twist, pose = [], []
    for k in range(len(run.t)):
        _, step, npose, _ = noisy.process(run.t[k], run.twist[k, 0], run.twist[k, 1],
                                          run.pose[k])
        twist.append([step.v, 0.0, step.w])
        pose.append(npose)
    data = PracticeRun(world=w, run=run, t=np.asarray(run.t, dtype=float),
                       truth=np.asarray(run.pose, dtype=float), odom_twist=np.array(twist),
                       odom_pose=np.array(pose), frames=frames,
                       marker_ids=np.asarray(run.marker_ids),
                       marker_xy=np.asarray(run.marker_xyz)[:, :2],
                       seed=int(seed), duration=duration)
    _RUN_CACHE[key] = data
    return data


def run_filters(data, filter_classes=None, params=None, deadline=None):
    """Run the EKF-SLAM pipeline over a :class:`PracticeRun`.

    Parameters
    ----------
    data : PracticeRun
    filter_classes : dict, optional
        ``{'TurtlebotVelocityEkf': cls, 'VelocityIntegrator': cls, 'TurtlebotEkfSlam': cls}``
        (any subset); default: the package's.
    params : dict, optional
        Overrides of ``core.pipeline.DEFAULTS``.
    deadline : float, optional
        ``time.time()`` after which :class:`CheckTimeout` is raised.

    Returns
    -------
    dict
        ``t`` (N,), ``pose`` (N, 3) and ``cov`` (N, 3, 3) after each odometry message,
        ``landmarks`` (OrderedDict id -> (mean (2,), cov (2, 2))), ``counters``, ``ate``
        (RMS position error against the truth, m).
    """
    if filter_classes is not None:      # the pipeline takes the three filters, nothing else
        filter_classes = dict((n, c) for n, c in filter_classes.items() if n in CLASS_NAMES[1:])
    pipe = EkfSlamPipeline(params, filter_classes=filter_classes)
    poses, covs = [], []
    for n, (kind, i) in enumerate(data.events()):
        if deadline is not None and n % 200 == 0 and time.time() > deadline:
            raise CheckTimeout('the run did not finish in its time budget')
        if kind == 'odom':
            pipe.on_odom(float(data.t[i]), data.odom_twist[i], data.odom_pose[i])
            pose, cov = pipe.pose()
            poses.append(np.asarray(pose, dtype=float).reshape(3))
            covs.append(np.asarray(cov, dtype=float).reshape(3, 3))
        else:
            pipe.on_markers(*data.frames[i])
    pose = np.array(poses)
    err = ate(pose, data.truth)['rmse'] if np.all(np.isfinite(pose)) else float('nan')
    return {'t': data.t, 'pose': pose, 'cov': np.array(covs), 'landmarks': pipe.landmarks(),
            'counters': dict(pipe.counters()), 'ate': float(err),
            'nees': mean_nees(pose, np.array(covs), data.truth)}


def mean_nees(pose, cov, truth):
    """Mean over the run of the pose NEES ``e^T P^-1 e`` (3 dof, yaw error wrapped); nan when
    a pose or covariance is not finite or a covariance is singular."""
    e = np.asarray(pose, dtype=float) - np.asarray(truth, dtype=float)
    e[:, 2] = wrap_angle(e[:, 2])
    try:
        return float(np.mean([ek.dot(np.linalg.solve(Pk, ek)) for ek, Pk in zip(e, cov)]))
    except (np.linalg.LinAlgError, ValueError):
        return float('nan')


_REFERENCE_RUNS = {}


def reference_run(data):
    """:func:`run_filters` of the package's classes over ``data`` (cached per run)."""
    key = id(data)
    if key not in _REFERENCE_RUNS:
        _REFERENCE_RUNS[key] = run_filters(data)
    return _REFERENCE_RUNS[key]
