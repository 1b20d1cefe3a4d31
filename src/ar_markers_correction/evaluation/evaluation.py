"""Evaluate a recorded run: accuracy of the EKF-SLAM and of the noisy odometry against the truth.

The command-line tool ``scripts/evaluate`` is :func:`main`; the demo calls :func:`evaluate_bag`
and :func:`plot_run` directly.  The maths is in :mod:`metrics` (ROS-free); the bag is read by
:mod:`bag_io`, imported only when a bag is read, so everything else here runs without ROS.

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
import argparse
import json
import math
import os
import sys

import numpy as np

from ar_markers_correction.evaluation import metrics
from ar_markers_correction.filters.gating import chi2_threshold

DEFAULT_TOPICS = {'truth': '/odom', 'estimate': '/turtlebotEKF/pose', 'odom': '/odomNoise',
                  'map': '/turtlebotEKF/map'}
#: Where ``sim_bag`` writes the true marker map; used when no world / topic is given.
DEFAULT_TRUTH_MAP_TOPIC = '/ground_truth/markers'
LABELS = {'estimate': 'EKF-SLAM', 'odom': 'noisy odometry'}
NEES_NOTE = ('NEES of (x, y, yaw) with raw errors (the covariance is about map, which the truth '
             'shares); band = 95 % band of the MEAN of N independent chi2(3) samples, '
             'chi2(3N)/N. Consecutive filter poses are strongly correlated, so the band is '
             'indicative only (far too narrow).')


class EvaluationError(ValueError):
    """A run that cannot be evaluated (the message says what is missing)."""


# ----------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------

def world_marker_map(path):
    """True marker map ``{id: (x, y, z)}`` of a world file (``simulator.load_world``)."""
    from ar_markers_correction.sim.simulator import load_world
    world = load_world(path)
    return dict((int(i), np.asarray(p, dtype=float))
                for i, p in zip(world.marker_ids, world.marker_positions))


def _sorted_track(track):
    if track is None:
        return None
    t, poses, cov = metrics.sort_trajectory(track['t'], track['poses'], track['covariances'])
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


def load_run(path, truth_topic=DEFAULT_TOPICS['truth'],
             estimate_topic=DEFAULT_TOPICS['estimate'], odom_topic=DEFAULT_TOPICS['odom'],
             map_topic=DEFAULT_TOPICS['map'], world=None, truth_map_topic=None):
    """Read a run from a bag: the three trajectories, the final map and the true map.

    Parameters
    ----------
    path : str
        The bag.
    truth_topic, estimate_topic, odom_topic : str
        nav_msgs/Odometry topics (``estimate_topic`` or ``odom_topic`` may be absent).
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
    from ar_markers_correction.tools import bag_io
    if world is not None and truth_map_topic is not None:
        raise EvaluationError('give either a world file or a truth map topic, not both')
    maps = {'map': map_topic}
    if world is None:
        maps['truth_map'] = truth_map_topic or DEFAULT_TRUTH_MAP_TOPIC
    run = bag_io.read_run(path, {'truth': truth_topic, 'estimate': estimate_topic,
                                 'odom': odom_topic}, maps)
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
    if world is not None:
        run['truth_map'] = world_marker_map(world)
        run['truth_map_source'] = 'world %s' % world
    elif run.get('truth_map') is not None:
        run['truth_map'] = dict((i, _as_xyz(v)) for i, v in run['truth_map'].items())
        run['truth_map_source'] = 'topic %s' % maps['truth_map']
    else:
        run['truth_map'] = None
        run['truth_map_source'] = None
    if truth_map_topic is not None and run['truth_map'] is None:
        raise EvaluationError('%s: no message on the truth map topic %s; topics: %s'
                              % (path, truth_map_topic, topics_seen))
    return run


# ----------------------------------------------------------------------------------------
# Evaluation
# ----------------------------------------------------------------------------------------

def evaluate_run(run, max_gap=metrics.DEFAULT_MAX_GAP, rpe_delta_s=1.0, rpe_delta_m=1.0,
                 probability=0.95):
    """The report of a run (see :func:`load_run` for ``run``; any dict of that shape will do).

    Returns
    -------
    dict
        ``bag``, ``topics`` (what was evaluated), ``settings``, ``trajectories``:
        ``{'estimate': ..., 'odom': ...}`` (:func:`metrics.evaluate_trajectory` plus
        ``topic``, ``frame_id``, ``label``; None when absent), ``map``
        (:func:`metrics.map_error` plus ``n_landmarks``, ``stamp``, ``source``; None without
        an estimated or a true map) and ``warnings`` (list of str).
    """
    truth = run['truth']
    report = {
        'bag': run.get('path'),
        'topics': dict(run.get('requested') or {}, truth_map=run.get('truth_map_source')),
        'settings': {'max_gap_s': max_gap, 'rpe_delta_s': rpe_delta_s,
                     'rpe_delta_m': rpe_delta_m, 'rpe_rel_tol': dict(metrics.DEFAULT_RPE_TOL),
                     'probability': probability,
                     'alignment': 'SE(2) least squares on the associated positions, no scale',
                     'units': 'm, rad, s', 'nees': NEES_NOTE},
        'trajectories': {}, 'map': None, 'warnings': [],
    }
    for name in ('estimate', 'odom'):
        track = run.get(name)
        if track is None or track['n_samples'] == 0:
            report['trajectories'][name] = None
            report['warnings'].append('no %s (%s) in the bag' % (
                LABELS[name], (run.get('requested') or {}).get(name, name)))
            continue
        try:
            res = metrics.evaluate_trajectory(
                track['t'], track['poses'], truth['t'], truth['poses'],
                track['covariances'], max_gap, rpe_delta_s, rpe_delta_m, probability)
        except ValueError as err:
            report['trajectories'][name] = None
            report['warnings'].append('%s: %s' % (LABELS[name], err))
            continue
        res.update(topic=track.get('topic'), frame_id=track.get('frame_id'),
                   label=LABELS[name])
        if track['covariances'] is None:
            report['warnings'].append('%s: no covariance, no NEES' % LABELS[name])
        report['trajectories'][name] = res
    est_map, true_map = run.get('map'), run.get('truth_map')
    if est_map is not None and true_map is not None:
        est = report['trajectories'].get('estimate')
        align = None
        if est is not None:
            a = est['ate_aligned']['alignment']
            align = (a['theta'], np.array([a['tx'], a['ty']]))
        res = metrics.map_error(est_map, true_map, align, probability)
        res.update(n_landmarks=len(est_map), n_true=len(true_map), stamp=run.get('map_stamp'),
                   source=run.get('truth_map_source'))
        report['map'] = res
    elif est_map is None:
        report['warnings'].append('no landmark map (%s) in the bag'
                                  % (run.get('requested') or {}).get('map', 'map'))
    else:
        report['warnings'].append('no true marker map (give --world or --truth-map-topic)')
    return report


def evaluate_bag(path, truth_topic=DEFAULT_TOPICS['truth'],
                 estimate_topic=DEFAULT_TOPICS['estimate'], odom_topic=DEFAULT_TOPICS['odom'],
                 map_topic=DEFAULT_TOPICS['map'], world=None, truth_map_topic=None,
                 out_dir=None, plot=True, max_gap=metrics.DEFAULT_MAX_GAP, rpe_delta_s=1.0,
                 rpe_delta_m=1.0, probability=0.95):
    """Load, evaluate and (with ``out_dir``) write the report, TUM files and plot of a bag.

    Parameters are those of :func:`load_run` and :func:`evaluate_run`; ``out_dir`` gets
    ``report.json``, ``trajectory_{estimate,truth,odom}.tum`` and, with ``plot``, ``plot.png``.

    Returns
    -------
    dict
        The report (:func:`evaluate_run`), with ``outputs`` ``{kind: path}`` when written.
    """
    run = load_run(path, truth_topic, estimate_topic, odom_topic, map_topic, world,
                   truth_map_topic)
    report = evaluate_run(run, max_gap, rpe_delta_s, rpe_delta_m, probability)
    if out_dir is not None:
        report['outputs'] = write_outputs(run, report, out_dir, plot)
    return report


def write_outputs(run, report, out_dir, plot=True):
    """Write ``report.json``, the TUM files and ``plot.png`` into ``out_dir`` (created).

    The TUM files hold the full tracks (sorted by stamp), not only the associated samples, so
    that evo or other tools can redo the association themselves.

    Returns
    -------
    dict
        ``{'report': path, 'tum_estimate': path, ..., 'plot': path}``.
    """
    if not os.path.isdir(out_dir):
        os.makedirs(out_dir)
    outputs = {}
    for name, fname in (('estimate', 'trajectory_estimate.tum'),
                        ('truth', 'trajectory_truth.tum'), ('odom', 'trajectory_odom.tum')):
        track = run.get(name)
        if track is not None:
            p = os.path.join(out_dir, fname)
            metrics.write_tum(p, track['t'], track['poses'])
            outputs['tum_' + name] = p
    if plot:
        outputs['plot'] = plot_run(run, report, os.path.join(out_dir, 'plot.png'))
    outputs['report'] = os.path.join(out_dir, 'report.json')
    report = dict(report, outputs=outputs)
    with open(outputs['report'], 'w') as f:
        json.dump(jsonable(report), f, indent=1, sort_keys=True, allow_nan=False)
        f.write('\n')
    return outputs


def jsonable(obj):
    """``obj`` with numpy values made plain Python and NaN / inf made None (strict JSON)."""
    if isinstance(obj, dict):
        return dict((str(k), jsonable(v)) for k, v in obj.items())
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


# ----------------------------------------------------------------------------------------
# Table and plot
# ----------------------------------------------------------------------------------------

def _fmt(v, scale=1.0, digits=3):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return '-'
    return '%.*f' % (digits, v * scale)


def format_table(report):
    """The short text table of a report: one column per trajectory, then the map."""
    deg = 180.0 / math.pi
    names = [n for n in ('estimate', 'odom')]
    cols = [report['trajectories'].get(n) for n in names]
    s = report['settings']

    def row(label, get, scale=1.0, digits=3):
        vals = []
        for c in cols:
            try:
                vals.append(_fmt(get(c), scale, digits) if c is not None else '-')
            except (KeyError, TypeError):
                vals.append('-')
        return '%-30s %14s %16s' % (label, vals[0], vals[1])

    def nees_band(c):
        n = c['nees']
        if n is None:
            return '-'
        return '%s [%s, %s]' % (_fmt(n['mean'], 1, 2), _fmt(n['band'][0], 1, 2),
                                _fmt(n['band'][1], 1, 2))

    lines = ['%-30s %14s %16s' % ('', LABELS['estimate'], LABELS['odom'])]
    lines.append(row('samples associated', lambda c: c['n_associated'], 1, 0))
    lines.append(row('ATE raw RMSE (m)', lambda c: c['ate_raw']['rmse']))
    lines.append(row('ATE raw max (m)', lambda c: c['ate_raw']['max']))
    lines.append(row('ATE SE(2)-aligned RMSE (m)', lambda c: c['ate_aligned']['rmse']))
    lines.append(row('heading raw RMS (deg)', lambda c: c['heading_raw']['rms'], deg, 2))
    lines.append(row('heading aligned RMS (deg)', lambda c: c['heading_aligned']['rms'], deg, 2))
    lines.append(row('RPE %g s trans RMSE (m)' % s['rpe_delta_s'],
                     lambda c: c['rpe_time']['trans']['rmse']))
    lines.append(row('RPE %g s rot RMSE (deg)' % s['rpe_delta_s'],
                     lambda c: c['rpe_time']['rot']['rmse'], deg, 2))
    lines.append(row('RPE %g m trans RMSE (m)' % s['rpe_delta_m'],
                     lambda c: c['rpe_distance']['trans']['rmse']))
    lines.append(row('RPE %g m rot RMSE (deg)' % s['rpe_delta_m'],
                     lambda c: c['rpe_distance']['rot']['rmse'], deg, 2))
    lines.append(row('NEES median (ideal 2.37)', lambda c: c['nees']['median'], 1, 2))
    lines.append('%-30s %14s %16s' % ('NEES mean [95 % band] (3)',
                                      *[nees_band(c) if c is not None else '-' for c in cols]))
    m = report.get('map')
    if m is not None:
        lines.append('map: %d of %d true markers found, missing %s, extra %s; RMSE raw %s m, '
                     'trajectory-aligned %s m, map-aligned %s m'
                     % (len(m['matched']), m['n_true'], m['missing'] or '-', m['extra'] or '-',
                        _fmt(m['rmse_raw']), _fmt(m['rmse_trajectory_aligned']),
                        _fmt(m['rmse_map_aligned'])))
        n = m['nees']
        lines.append('map NEES (2 dof): mean %s [95 %% band %s, %s] over %d landmarks, '
                     'median %s' % (_fmt(n['mean'], 1, 2), _fmt(n['band'][0], 1, 2),
                                    _fmt(n['band'][1], 1, 2), n['n'], _fmt(n['median'], 1, 2)))
    for w in report.get('warnings', []):
        lines.append('warning: %s' % w)
    return '\n'.join(lines)


def covariance_ellipse(mean, cov, probability=0.95, n=72):
    """Points (n+1, 2) of the ``probability`` confidence ellipse of a 2-D Gaussian."""
    k = math.sqrt(chi2_threshold(probability, 2))
    cov = np.asarray(cov, dtype=float).reshape(2, 2)
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    vals = np.maximum(vals, 0.0)
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    circle = np.vstack([np.cos(a), np.sin(a)])
    return vecs.dot(np.diag(k * np.sqrt(vals))).dot(circle).T + np.asarray(mean)[None, :2]


def plot_run(run, report=None, path='plot.png', title=None, probability=0.95):
    """Plot a run like the thesis' Figure 10.4 and save it as a PNG.

    Drawn: the landmarks found with their ``probability`` ellipses and ids, the true markers,
    the EKF path, the truth path and the noisy odometry; equal axes and a legend.  Uses
    matplotlib's Agg canvas directly (no display, no global backend change).

    Returns
    -------
    str
        ``path``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(8.0, 7.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    styles = (('truth', 'ground truth (%s)', dict(color='#2ca02c', lw=3.5, alpha=0.7)),
              ('odom', 'noisy odometry (%s)', dict(color='#d62728', lw=1.2, ls='--')),
              ('estimate', 'EKF-SLAM pose (%s)', dict(color='#1f77b4', lw=1.5)))
    for name, label, style in styles:
        track = run.get(name)
        if track is not None and track['n_samples']:
            p = track['poses']
            ax.plot(p[:, 0], p[:, 1], label=label % track.get('topic', name), **style)
    truth = run.get('truth')
    if truth is not None and truth['n_samples']:
        ax.plot(truth['poses'][0, 0], truth['poses'][0, 1], 'o', color='k', ms=6, label='start')
    true_map = run.get('truth_map')
    if true_map:
        ids = sorted(true_map)
        xy = np.array([metrics.landmark_position(true_map[i]) for i in ids])
        ax.plot(xy[:, 0], xy[:, 1], 's', color='k', mfc='none', ms=9, mew=1.5,
                label='true markers')
        for i, (x, y) in zip(ids, xy):
            ax.annotate(str(i), (x, y), xytext=(6, -12), textcoords='offset points',
                        fontsize=8, color='k')
    est_map = run.get('map')
    if est_map:
        first = True
        for i in sorted(est_map):
            mean, cov = est_map[i]
            ax.plot(mean[0], mean[1], 'x', color='m', ms=8, mew=2,
                    label='landmarks found (%g %% ellipses)' % (100 * probability)
                    if first else None)
            if cov is not None and np.all(np.isfinite(cov)):
                e = covariance_ellipse(mean, cov, probability)
                ax.plot(e[:, 0], e[:, 1], color='m', lw=1.0)
            ax.annotate(str(i), (mean[0], mean[1]), xytext=(5, 5), textcoords='offset points',
                        fontsize=9, color='m', fontweight='bold')
            first = False
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    if title is None:
        title = os.path.basename(run.get('path') or '')
        parts = []
        for name in ('estimate', 'odom'):
            c = (report or {}).get('trajectories', {}).get(name)
            if c is not None:
                parts.append('%s ATE %.3f m raw, %.3f m aligned' % (
                    LABELS[name], c['ate_raw']['rmse'], c['ate_aligned']['rmse']))
        if parts:
            title = title + '\n' + '; '.join(parts)
    ax.set_title(title, fontsize=9)
    ax.legend(loc='best', fontsize=8, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path)
    return path


# ----------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------

def build_parser():
    ap = argparse.ArgumentParser(
        prog='evaluate', description='Accuracy of the EKF-SLAM and of the noisy odometry of a '
        'recorded run against its ground truth (ATE raw / SE(2)-aligned, RPE, heading, map, '
        'NEES).')
    ap.add_argument('bag', help='the recorded run (RUN.bag)')
    ap.add_argument('--truth-topic', default=DEFAULT_TOPICS['truth'])
    ap.add_argument('--estimate-topic', default=DEFAULT_TOPICS['estimate'])
    ap.add_argument('--odom-topic', default=DEFAULT_TOPICS['odom'])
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
    ap.add_argument('--max-gap', type=float, default=metrics.DEFAULT_MAX_GAP,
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
    if args.json:
        sys.stdout.write(json.dumps(jsonable(report), indent=1, sort_keys=True) + '\n')
    else:
        print('%s' % args.bag)
        print(format_table(report))
        if args.out:
            print('written: %s' % ', '.join(sorted(report['outputs'].values())))
    return 0
