"""Evaluate a run: accuracy of the EKF-SLAM and of the noisy odometry against the truth (ROS-free).

A run is a dict of plain numpy data: what :func:`ar_markers_correction.tools.evaluate.load_run`
reads from a bag (``scripts/evaluate``), or any dict of that shape.  The maths is in
:mod:`~ar_markers_correction.evaluation.metrics` and the modules it lists; the report's table,
plot and files are written by :mod:`~ar_markers_correction.evaluation.outputs`.

What is compared
----------------
* truth ``/odom`` (frame ``odom``, which coincides with ``map`` at the start of a run);
* the EKF-SLAM pose ``/turtlebotEKF/pose`` (frame ``map``, with its covariance);
* the noisy odometry ``/odomNoise`` (frame ``odom_noise``, same origin, with its covariance);
* the EKF's final landmark map ``/turtlebotEKF/map`` against the true markers: a world file
  (``config/worlds/*.yaml``) or a topic (LandmarkArray, or the MarkerArray ``sim_bag`` writes
  on ``/ground_truth/markers``, used when present and nothing else is given).

Each estimate is associated with the truth interpolated at its stamps; the report gives the ATE
raw and SE(2)-aligned, the heading error, the RPE over 1 s and over 1 m of truth path (it is
alignment-invariant), the pose NEES with the 95 % band of its mean, and the map errors (raw,
with the trajectory's alignment, with the map's own alignment; per-landmark NEES).  JSON units:
metres, radians, seconds; the printed table shows angles in degrees.
"""
import numpy as np

from ar_markers_correction.evaluation.association import DEFAULT_MAX_GAP
from ar_markers_correction.evaluation.landmark_map import map_error
from ar_markers_correction.evaluation.metrics import evaluate_trajectory
from ar_markers_correction.evaluation.rpe import DEFAULT_RPE_TOL

LABELS = {'estimate': 'EKF-SLAM', 'odom': 'noisy odometry'}
NEES_NOTE = ('NEES of (x, y, yaw) with raw errors (the covariance is about map, which the truth '
             'shares); band = 95 % band of the MEAN of N independent chi2(3) samples, '
             'chi2(3N)/N. Consecutive filter poses are strongly correlated, so the band is '
             'indicative only (far too narrow).')


def world_marker_map(path):
    """True marker map ``{id: (x, y, z)}`` of a world file (``sim.world.load_world``)."""
    from ar_markers_correction.sim.world import load_world
    world = load_world(path)
    return dict((int(i), np.asarray(p, dtype=float))
                for i, p in zip(world.marker_ids, world.marker_positions))


def evaluate_run(run, max_gap=DEFAULT_MAX_GAP, rpe_delta_s=1.0, rpe_delta_m=1.0,
                 probability=0.95):
    """The report of a run.

    Parameters
    ----------
    run : dict
        ``path``, ``requested`` (topics), ``truth``, ``estimate``, ``odom`` (tracks ``t,
        poses, covariances, topic, frame_id, n_samples``; None if absent), ``map``,
        ``truth_map``, ``map_stamp``, ``truth_map_source``: see
        :func:`ar_markers_correction.tools.evaluate.load_run`.
    max_gap, rpe_delta_s, rpe_delta_m, probability
        See :func:`~ar_markers_correction.evaluation.metrics.evaluate_trajectory`.

    Returns
    -------
    dict
        ``bag``, ``topics`` (what was evaluated), ``settings``, ``trajectories``:
        ``{'estimate': ..., 'odom': ...}`` (:func:`metrics.evaluate_trajectory` plus
        ``topic``, ``frame_id``, ``label``; None when absent), ``map``
        (:func:`landmark_map.map_error` plus ``n_landmarks``, ``stamp``, ``source``; None
        without an estimated or a true map) and ``warnings`` (list of str).
    """
    truth = run['truth']
    report = {
        'bag': run.get('path'),
        'topics': dict(run.get('requested') or {}, truth_map=run.get('truth_map_source')),
        'settings': {'max_gap_s': max_gap, 'rpe_delta_s': rpe_delta_s,
                     'rpe_delta_m': rpe_delta_m, 'rpe_rel_tol': dict(DEFAULT_RPE_TOL),
                     'probability': probability,
                     'alignment': 'SE(2) least squares on the associated positions, no scale',
                     'units': 'm, rad, s', 'nees': NEES_NOTE},
        'trajectories': {}, 'map': None, 'warnings': [],
    }
    for name in ('estimate', 'odom'):
        report['trajectories'][name] = _evaluate_track(
            run, name, truth, report['warnings'], max_gap, rpe_delta_s, rpe_delta_m,
            probability)
    _evaluate_map(run, report, probability)
    return report


def _evaluate_track(run, name, truth, warnings, max_gap, rpe_delta_s, rpe_delta_m,
                    probability):
    """The ``trajectories[name]`` entry of :func:`evaluate_run` (None when the track is absent
    or cannot be associated); the warnings it gives are appended to ``warnings``."""
    track = run.get(name)
    if track is None or track['n_samples'] == 0:
        warnings.append('no %s (%s) in the bag' % (
            LABELS[name], (run.get('requested') or {}).get(name, name)))
        return None
    try:
        res = evaluate_trajectory(
            track['t'], track['poses'], truth['t'], truth['poses'],
            track['covariances'], max_gap, rpe_delta_s, rpe_delta_m, probability)
    except ValueError as err:
        warnings.append('%s: %s' % (LABELS[name], err))
        return None
    res.update(topic=track.get('topic'), frame_id=track.get('frame_id'), label=LABELS[name])
    if track['covariances'] is None:
        warnings.append('%s: no covariance, no NEES' % LABELS[name])
    return res


def _evaluate_map(run, report, probability):
    """Set ``report['map']`` (the estimated map against the true one, with the EKF
    trajectory's alignment), or add a warning saying which map is missing."""
    est_map, true_map = run.get('map'), run.get('truth_map')
    if est_map is not None and true_map is not None:
        est = report['trajectories'].get('estimate')
        align = None
        if est is not None:
            a = est['ate_aligned']['alignment']
            align = (a['theta'], np.array([a['tx'], a['ty']]))
        res = map_error(est_map, true_map, align, probability)
        res.update(n_landmarks=len(est_map), n_true=len(true_map), stamp=run.get('map_stamp'),
                   source=run.get('truth_map_source'))
        report['map'] = res
    elif est_map is None:
        report['warnings'].append('no landmark map (%s) in the bag'
                                  % (run.get('requested') or {}).get('map', 'map'))
    else:
        report['warnings'].append('no true marker map (give --world or --truth-map-topic)')
