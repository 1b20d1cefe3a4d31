"""``evaluate``: read a recorded run from a bag and evaluate it against its ground truth.

The command-line tool ``scripts/evaluate`` is :func:`main`; the demo calls :func:`evaluate_bag`.
The bag is read by :mod:`~ar_markers_correction.tools.bag_io`; what is compared and how is
:mod:`ar_markers_correction.evaluation.evaluation` (ROS-free, as is the maths of
:mod:`ar_markers_correction.evaluation.metrics`), the table, plot and files
:mod:`ar_markers_correction.evaluation.outputs`.
"""
import argparse
import json
import sys

import numpy as np

from ar_markers_correction.evaluation.association import DEFAULT_MAX_GAP, sort_trajectory
from ar_markers_correction.evaluation.evaluation import evaluate_run, world_marker_map
from ar_markers_correction.evaluation.outputs import format_table, jsonable, write_outputs
from ar_markers_correction.tools import bag_io

DEFAULT_TOPICS = {'truth': '/odom', 'estimate': '/turtlebotEKF/pose', 'odom': '/odomNoise',
                  'map': '/turtlebotEKF/map'}
#: A recorded run's own ground truth (MRCLAM's Vicon, run_offline carries it): the truth
#: when the bag has it and no truth topic is given.
GROUND_TRUTH_TOPIC = '/ground_truth/odom'
#: The odometry topic the EKF reads when no odomNoise runs.
EKF_ODOM_INPUT = '/odom'


def choose_truth_topic(topics, truth_topic=None):
    """``(truth topic, warnings)`` for a bag with ``topics`` ({topic: ...}): the given one, else
    :data:`GROUND_TRUTH_TOPIC` when present, else ``/odom``. A warning when the truth is the
    odometry the EKF itself read (``/odom`` and no ``/odomNoise``: the errors are then
    against the EKF's own input, not a ground truth), or when a ground truth is in the bag
    but another topic was chosen."""
    chosen = truth_topic or (GROUND_TRUTH_TOPIC if GROUND_TRUTH_TOPIC in topics
                             else DEFAULT_TOPICS['truth'])
    warnings = []
    if chosen == EKF_ODOM_INPUT and DEFAULT_TOPICS['odom'] not in topics:
        warnings.append('the truth topic %s is the odometry the EKF read (no %s in the bag): '
                        'unless it is exact (a simulation), the errors are against the EKF\'s '
                        'own input, not a ground truth%s' % (
                            chosen, DEFAULT_TOPICS['odom'],
                            '; the bag has %s' % GROUND_TRUTH_TOPIC
                            if GROUND_TRUTH_TOPIC in topics else ''))
    elif GROUND_TRUTH_TOPIC in topics and chosen != GROUND_TRUTH_TOPIC:
        warnings.append('the bag has a ground truth on %s, but %s is used as the truth'
                        % (GROUND_TRUTH_TOPIC, chosen))
    return chosen, warnings


#: Where ``sim_bag`` writes the true marker map; used when no world / topic is given.
DEFAULT_TRUTH_MAP_TOPIC = '/ground_truth/markers'


class EvaluationError(ValueError):
    """A run that cannot be evaluated (the message says what is missing)."""


def _sorted_track(track):
    if track is None:
        return None
    t, poses, cov = sort_trajectory(track['t'], track['poses'], track['covariances'])
    out = dict(track)
    out.update(t=t, poses=poses, covariances=cov, n_samples=int(t.size))
    return out


def _as_xyz(value):
    """(3,) position of a true-map entry: ``(x, y[, z])`` or a LandmarkArray's ``(mean, cov)``
    (z = 0)."""
    if isinstance(value, tuple) and len(value) == 2 and np.ndim(value[0]) >= 1:
        value = value[0]
    a = np.asarray(value, dtype=float).reshape(-1)
    return a[:3].copy() if a.size >= 3 else np.append(a[:2], 0.0)


def _topics(path, truth_topic, odom_topic):
    """``(truth topic, odometry topic, warnings)`` of the bag (see :func:`load_run`)."""
    topics = bag_io.bag_topics(path)
    truth_topic, warnings = choose_truth_topic(topics, truth_topic)
    if odom_topic is None:
        odom_topic = DEFAULT_TOPICS['odom'] if DEFAULT_TOPICS['odom'] in topics else EKF_ODOM_INPUT
    return truth_topic, odom_topic, warnings


def load_run(path, truth_topic=None,
             estimate_topic=DEFAULT_TOPICS['estimate'], odom_topic=None,
             map_topic=DEFAULT_TOPICS['map'], world=None, truth_map_topic=None):
    """Read a run from a bag: the three trajectories, the final map and the true map.

    Parameters
    ----------
    path : str
        The bag.
    truth_topic, estimate_topic, odom_topic : str
        nav_msgs/Odometry topics (``estimate_topic`` or ``odom_topic`` may be absent);
        ``truth_topic`` None: :func:`choose_truth_topic`; ``odom_topic`` None: ``/odomNoise``,
        or ``/odom`` in a bag without it (no odomNoise ran: the EKF read ``/odom``).
    map_topic : str
        The EKF's LandmarkArray (may be absent).
    world : str, optional
        A world YAML file giving the true markers.
    truth_map_topic : str, optional
        A LandmarkArray or MarkerArray topic giving them instead; when neither is given,
        :data:`DEFAULT_TRUTH_MAP_TOPIC` is used if the bag has it.

    Returns
    -------
    dict
        ``path``, ``topics`` (bag content), ``truth``, ``estimate``, ``odom`` (tracks sorted by
        stamp, duplicates removed: ``t, poses, covariances, topic, frame_id, n_messages,
        n_samples``; None if absent), ``map`` (``{id: (mean, cov)}`` or None), ``map_stamp``,
        ``truth_map`` (``{id: (x, y, z)}`` or None), ``truth_map_source`` (str or None),
        ``requested`` (the topics asked for).

    Raises
    ------
    EvaluationError
        When the bag has no truth, or neither an estimate nor odometry.
    """
    if world is not None and truth_map_topic is not None:
        raise EvaluationError('give either a world file or a truth map topic, not both')
    maps = {'map': map_topic}
    if world is None:
        maps['truth_map'] = truth_map_topic or DEFAULT_TRUTH_MAP_TOPIC
    truth_topic, odom_topic, warnings = _topics(path, truth_topic, odom_topic)
    run = bag_io.read_run(path, {'truth': truth_topic, 'estimate': estimate_topic,
                                 'odom': odom_topic}, maps)
    run['warnings'] = warnings
    for name in ('truth', 'estimate', 'odom'):
        run[name] = _sorted_track(run[name])
    topics_seen = ', '.join('%s (%s)' % (k, v[0]) for k, v in sorted(run['topics'].items()))
    if run['truth'] is None or run['truth']['n_samples'] == 0:
        raise EvaluationError('%s: no ground truth on %s; topics in the bag: %s'
                              % (path, truth_topic, topics_seen or 'none'))
    if run['estimate'] is None and run['odom'] is None:
        raise EvaluationError('%s: neither %s nor %s is in the bag; topics: %s'
                              % (path, estimate_topic, odom_topic, topics_seen or 'none'))
    run['requested'] = {'truth': truth_topic, 'estimate': estimate_topic, 'odom': odom_topic,
                        'map': map_topic}
    _set_truth_map(run, world, maps.get('truth_map'))
    if truth_map_topic is not None and run['truth_map'] is None:
        raise EvaluationError('%s: no message on the truth map topic %s; topics: %s'
                              % (path, truth_map_topic, topics_seen))
    return run


def _set_truth_map(run, world, truth_map_topic):
    """Set ``run['truth_map']`` (``{id: (x, y, z)}`` or None) and ``run['truth_map_source']``:
    from the world file when given, else from what was read on ``truth_map_topic``."""
    if world is not None:
        run['truth_map'] = world_marker_map(world)
        run['truth_map_source'] = 'world %s' % world
    elif run.get('truth_map') is not None:
        run['truth_map'] = dict((i, _as_xyz(v)) for i, v in run['truth_map'].items())
        run['truth_map_source'] = 'topic %s' % truth_map_topic
    else:
        run['truth_map'] = None
        run['truth_map_source'] = None


def evaluate_bag(path, truth_topic=None,
                 estimate_topic=DEFAULT_TOPICS['estimate'], odom_topic=None,
                 map_topic=DEFAULT_TOPICS['map'], world=None, truth_map_topic=None,
                 out_dir=None, plot=True, max_gap=DEFAULT_MAX_GAP, rpe_delta_s=1.0,
                 rpe_delta_m=1.0, probability=0.95, label=None):
    """Load, evaluate and (with ``out_dir``) write the report, TUM files and plot of a bag.

    Parameters are those of :func:`load_run` and of :func:`evaluation.evaluate_run`;
    ``label`` names the run in the plot's title (default: the bag's file name);
    ``out_dir`` gets ``report.json``, ``trajectory_{estimate,truth,odom}.tum`` and, with
    ``plot``, ``plot.png`` (:func:`outputs.write_outputs`).

    Returns
    -------
    dict
        The report (:func:`evaluation.evaluate_run`), with ``outputs`` ``{kind: path}`` when
        written.
    """
    run = load_run(path, truth_topic, estimate_topic, odom_topic, map_topic, world,
                   truth_map_topic)
    report = evaluate_run(run, max_gap, rpe_delta_s, rpe_delta_m, probability)
    report['truth_topic'] = run['requested']['truth']
    report['truth_warnings'] = list(run['warnings'])
    report['warnings'] = report['truth_warnings'] + report.get('warnings', [])
    if label:
        run['label'] = label
    if out_dir is not None:
        report['outputs'] = write_outputs(run, report, out_dir, plot)
    return report


def build_parser():
    ap = argparse.ArgumentParser(
        prog='evaluate', description='Accuracy of the EKF-SLAM and of the noisy odometry of a '
        'recorded run against its ground truth (ATE raw / SE(2)-aligned, RPE, heading, map, '
        'NEES).')
    ap.add_argument('bag', help='the recorded run (RUN.bag)')
    ap.add_argument('--truth-topic', default=None, help='nav_msgs/Odometry of the truth '
                    '(default: %s when in the bag, else %s)'
                    % (GROUND_TRUTH_TOPIC, DEFAULT_TOPICS['truth']))
    ap.add_argument('--estimate-topic', default=DEFAULT_TOPICS['estimate'])
    ap.add_argument('--odom-topic', default=None, help='the odometry to compare (default: '
                    '/odomNoise, or /odom in a bag without it)')
    ap.add_argument('--map-topic', default=DEFAULT_TOPICS['map'])
    g = ap.add_mutually_exclusive_group()
    g.add_argument('--world', help='world YAML with the true markers (config/worlds/*.yaml)')
    g.add_argument('--truth-map-topic', help='LandmarkArray or MarkerArray topic with the true '
                   'markers (default: %s when in the bag)' % DEFAULT_TRUTH_MAP_TOPIC)
    ap.add_argument('--out', metavar='DIR', help='write report.json, the TUM files and '
                    'plot.png here')
    ap.add_argument('--json', action='store_true', help='print the report as JSON, not the '
                    'table')
    ap.add_argument('--no-plot', action='store_true', help='do not draw plot.png')
    ap.add_argument('--max-gap', type=float, default=DEFAULT_MAX_GAP,
                    help='s, largest truth gap to interpolate over (default %(default)s)')
    ap.add_argument('--rpe-delta-s', type=float, default=1.0, help='s (default %(default)s)')
    ap.add_argument('--rpe-delta-m', type=float, default=1.0, help='m (default %(default)s)')
    return ap


def main(argv=None):
    """``evaluate RUN.bag [options]``; returns the exit status (2 on unusable input)."""
    args = build_parser().parse_args(argv)
    try:
        report = evaluate_bag(args.bag, args.truth_topic, args.estimate_topic, args.odom_topic,
                              args.map_topic, args.world, args.truth_map_topic, args.out,
                              not args.no_plot, args.max_gap, args.rpe_delta_s, args.rpe_delta_m)
    except (ValueError, IOError, OSError) as err:
        sys.stderr.write('evaluate: %s\n' % err)
        return 2
    for warning in report['truth_warnings']:
        sys.stderr.write('evaluate: WARNING: %s\n' % warning)
    if args.json:
        sys.stdout.write(json.dumps(jsonable(report), indent=1, sort_keys=True) + '\n')
    else:
        print('%s' % args.bag)
        print(format_table(report))
        if args.out:
            print('written: %s' % ', '.join(sorted(report['outputs'].values())))
    return 0
