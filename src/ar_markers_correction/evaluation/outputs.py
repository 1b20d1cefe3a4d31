"""What an evaluation gives: the text table, the plot, the JSON report and TUM files (ROS-free).

The report is :func:`~ar_markers_correction.evaluation.evaluation.evaluate_run`'s; the run the
dict of tracks and maps it was computed from.  The plot uses matplotlib's Agg canvas directly
(no display, no global backend change).
"""
import json
import math
import os

import numpy as np

from ar_markers_correction.core.transforms import ellipse_points
from ar_markers_correction.evaluation.evaluation import LABELS
from ar_markers_correction.evaluation.landmark_map import landmark_position
from ar_markers_correction.evaluation.tum import write_tum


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
            write_tum(p, track['t'], track['poses'])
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
    run_figure(run, report, title, probability).savefig(path, bbox_inches='tight')
    return path


def run_figure(run, report=None, title=None, probability=0.95):
    """The matplotlib Figure of :func:`plot_run` (Agg canvas); the legend sits beside the
    axes, so it never hides a marker, and each id is written once (at its landmark, or at
    the true marker when it was not found)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(10.5, 7.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    _plot_tracks(ax, run)
    est_map = run.get('map') or {}
    _plot_true_markers(ax, run.get('truth_map'), set(est_map))
    _plot_landmarks(ax, est_map, probability)
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title(_plot_title(run, report) if title is None else title, fontsize=9)
    ax.legend(loc='upper left', bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8)
    fig.tight_layout()
    return fig


def _plot_tracks(ax, run):
    """The truth, noisy odometry and EKF paths of ``run``, and the start point."""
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


def _plot_true_markers(ax, true_map, found=()):
    """The true markers (``{id: position}``, may be None or empty) with the ids of those not
    in ``found`` (the found ones are labelled at their landmark)."""
    if not true_map:
        return
    ids = sorted(true_map)
    xy = np.array([landmark_position(true_map[i]) for i in ids])
    ax.plot(xy[:, 0], xy[:, 1], 's', color='k', mfc='none', ms=9, mew=1.5,
            label='true markers')
    for i, (x, y) in zip(ids, xy):
        if i not in found:
            ax.annotate(str(i), (x, y), xytext=(6, -12), textcoords='offset points',
                        fontsize=8, color='k')


def _plot_landmarks(ax, est_map, probability):
    """The estimated landmarks (``{id: (mean, cov)}``, may be None or empty), their
    ``probability`` ellipses and ids."""
    if not est_map:
        return
    first = True
    for i in sorted(est_map):
        mean, cov = est_map[i]
        ax.plot(mean[0], mean[1], 'x', color='m', ms=8, mew=2,
                label='landmarks found (%g %% ellipses)' % (100 * probability)
                if first else None)
        if cov is not None and np.all(np.isfinite(cov)):
            e = ellipse_points(np.asarray(mean, dtype=float)[:2],
                               np.asarray(cov, dtype=float).reshape(2, 2), probability, n=72)
            ax.plot(e[:, 0], e[:, 1], color='m', lw=1.0)
        ax.annotate(str(i), (mean[0], mean[1]), xytext=(5, 5), textcoords='offset points',
                    fontsize=9, color='m', fontweight='bold')
        first = False


def _plot_title(run, report):
    """The run's ``label`` (default: the bag's name) and, per trajectory of ``report``, its
    raw and aligned ATE."""
    title = run.get('label') or os.path.basename(run.get('path') or '')
    parts = []
    for name in ('estimate', 'odom'):
        c = (report or {}).get('trajectories', {}).get(name)
        if c is not None:
            parts.append('%s ATE %.3f m raw, %.3f m aligned' % (
                LABELS[name], c['ate_raw']['rmse'], c['ate_aligned']['rmse']))
    if parts:
        title = title + '\n' + '; '.join(parts)
    return title
