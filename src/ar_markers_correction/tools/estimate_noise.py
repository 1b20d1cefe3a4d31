"""``estimate_noise``: the odometry and sighting noise of a recorded run with a ground truth,
as the runner config the EKF reads.

    estimate_noise RUN.bag [RUN2.bag ...] [--config config/mrclam.yaml] [--window 1.0]
                   [--out noise.yaml] [--ekf-nees]

RUN.bag has our topics (``/odom``; markers on ``/ar_detector/ar_markers``) and the truth on
``/ground_truth/odom`` (nav_msgs/Odometry: motion capture, or poses surveyed against a marker
map) and ``/ground_truth/markers`` (the surveyed marker map); ``scripts/mrclam_to_bag``
writes such bags. Several bags (runs of one robot, or robots with one camera model) are
pooled.

* **Odometry**: cut into windows of ``--window`` s; the true increment of each window (in
  its start frame) against the odometry's as the EKF integrates it (the config's ``ekf``
  options: hold, delay, scale) gives the residuals, and the maximum-likelihood
  ``twist_sigma_linear`` / ``twist_sigma_constant`` of the ``integrator_noise: velocity``
  model (:mod:`calibration.noise_fit`). Printed: the estimate beside the config's values and
  the increment NEES (3 dof, ideal 3; per axis, ideal 1) with each.
* **Sightings** (when every run has ``/ground_truth/markers``): each marker sighting,
  bias-corrected with the config's ``calibration`` and gated by its ``accepted_ids`` /
  ``max_range``, against the landmark seen from the true pose through the config's
  ``mount``; the robust shape of the errors along / across the line of sight, their
  maximum-likelihood scale, and the information inflation of their correlation in time
  give ``polyZ_dev`` / ``polyX_dev`` (σ along / across the ray, ``measurement_cov_frame:
  ray``; :mod:`calibration.sighting_fit` explains).

With ``--ekf-nees`` the EKF's pose NEES over each run (the whole pipeline) with the config
and with the estimate. ``--out`` writes the runner config with the estimates in (the
``--config`` file's settings otherwise unchanged, the report as comments): what
``run_offline --config``, ``bench/mrclam --config`` and ``mrclam.load_config`` read; for the
live nodes its ``ekf`` section is ``ekf_params`` and its ``calibration`` section the
``calibration_file`` (``mrclam.export_config``).
"""
import argparse
import sys

import numpy as np
import yaml

from ar_markers_correction.calibration import noise_fit, sighting_fit
from ar_markers_correction.core.calibration_model import CalibrationModel
from ar_markers_correction.core.pipeline import merge_params
from ar_markers_correction.core.pipeline_runner import mount_transform
from ar_markers_correction.datasets import mrclam, mrclam_motion


def build_parser():
    ap = argparse.ArgumentParser(prog='estimate_noise', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bags', nargs='+', metavar='bag')
    ap.add_argument('--config', default=None, help='runner config with an ekf section '
                    '(config/mrclam.yaml); default: the EKF defaults')
    ap.add_argument('--window', type=float, default=1.0, help='s per window (default 1.0)')
    ap.add_argument('--max-gap', type=float, default=0.2,
                    help='s, windows with a longer truth gap are left out (default 0.2)')
    ap.add_argument('--out', help='write the runner config with the estimates (YAML) here')
    ap.add_argument('--ekf-nees', action='store_true',
                    help='also run the EKF with both and report its pose NEES')
    return ap


def _load(path):
    from ar_markers_correction.tools import mrclam_bag
    evs, truth = mrclam_bag.bag_events(path)
    odom = [(e[1], e[2][0], e[2][1]) for e in evs if e[0] == 'odom']
    if len(truth['t']) < 2 or len(odom) < 2:
        raise ValueError('%s: needs /odom and /ground_truth/odom messages' % path)
    return evs, truth, np.array(odom)


def residuals(params, odom, truth, window, max_gap):
    """``(window boundaries, mask of the good windows, residuals (K-1, 3), window sums,
    pieces)`` of one run."""
    pieces = noise_fit.odometry_pieces(odom[:, 0], odom[:, 1], odom[:, 2], params)
    lo, hi = max(pieces[0][0], truth['t'][0]), min(pieces[1][-1], truth['t'][-1])
    keys = noise_fit.key_times(lo, hi, window)
    inc, _, _ = mrclam_motion.preintegrate(pieces, keys, params)
    r = noise_fit.truth_increments(truth['t'], truth['pose'], keys) - inc
    r[:, 2] = np.arctan2(np.sin(r[:, 2]), np.cos(r[:, 2]))
    S = noise_fit.window_sums(pieces, keys, float(params['max_dt']))
    ok = noise_fit.good_windows(truth['t'], keys, max_gap)
    return keys, ok, r, S, pieces


def _ekf_nees(cfg, evs, truth):
    """Median and mean pose NEES of the EKF over one run with the runner config ``cfg``."""
    args = mrclam.runner_args(cfg) if cfg else {'noise': False}
    res = mrclam.run_events(evs, **args)
    t = np.asarray(res['t'])
    inside = (t >= truth['t'][0]) & (t <= truth['t'][-1])
    yaw = np.unwrap(truth['pose'][:, 2])
    ref = np.column_stack([np.interp(t, truth['t'], truth['pose'][:, 0]),
                           np.interp(t, truth['t'], truth['pose'][:, 1]),
                           np.interp(t, truth['t'], yaw)])
    e = res['pose'] - ref
    e[:, 2] = np.arctan2(np.sin(e[:, 2]), np.cos(e[:, 2]))
    n = np.array([float(x.dot(np.linalg.solve(C, x))) for x, C in zip(e, res['cov'])])[inside]
    return float(np.median(n)), float(np.mean(n))


def _odometry_part(args, before, runs, lines):
    """The odometry fit over the pooled ``runs`` (appends to ``lines``); the estimated ekf
    options."""
    r = np.concatenate([run[5][run[4]] for run in runs])
    S = np.concatenate([run[6][run[4]] for run in runs])
    t = np.concatenate([run[3][:-1][run[4]] for run in runs])
    group = np.concatenate([np.full(int(run[4].sum()), k) for k, run in enumerate(runs)])
    tau = float(before['twist_noise_averaging'])
    lin, const = noise_fit.fit_odometry_noise(r, S, tau)
    kappa, lag = noise_fit.window_inflation(r, S, tau, lin, const, t, group, args.window)
    f = np.sqrt(kappa)
    lines += ['%s: %d windows of %.2f s (%d left out: truth gaps)'
              % (' '.join(args.bags), len(r), args.window,
                 sum(int((~run[4]).sum()) for run in runs)),
              'window correlation kappa x %.1f, y %.1f, yaw %.1f (lags < %s s): the ML sigmas '
              'x sqrt(kappa) are written' % (tuple(kappa) + (np.round(lag, 1).tolist(),)),
              '                      config            ML (white)        written']
    ml = {'twist_sigma_linear': lin, 'twist_sigma_constant': const}
    after = dict((k, [float(x) for x in np.asarray(v) * f]) for k, v in ml.items())
    for name in ('twist_sigma_linear', 'twist_sigma_constant'):
        lines.append('%-21s %-17s %-17s %s' % (name, np.round(before[name], 4).tolist(),
                                               np.round(ml[name], 4).tolist(),
                                               np.round(after[name], 4).tolist()))
    for label, p in (('config', before), ('estimated', merge_params(dict(before, **ml))),
                     ('written', merge_params(dict(before, **after)))):
        cov = np.concatenate([mrclam_motion.preintegrate(run[7], run[3], p)[1][run[4]]
                              for run in runs])
        n = noise_fit.increment_nees(r, cov)
        lines.append('increment NEES, %-9s mean %.2f, median %.2f (ideal 3, 2.37); per axis '
                     'x %.2f, y %.2f, yaw %.2f (ideal 1)'
                     % ((label, float(np.mean(n)), float(np.median(n)))
                        + tuple(noise_fit.axis_nees(r, cov).tolist())))
    return after


def _sightings(cfg, runs, max_gap):
    """The sightings of every run against its truth, pooled (:mod:`calibration.sighting_fit`);
    None when a run has no surveyed map (``/ground_truth/markers``)."""
    if any(not run[2].get('landmarks') for run in runs):
        return None
    cal = CalibrationModel.from_dict(cfg['calibration']) if cfg else \
        CalibrationModel.thesis_default()
    mount = mount_transform(cfg.get('mount') if cfg else None)
    ids = [int(i) for i in cfg['accepted_ids']] if cfg else None
    parts = []
    for k, run in enumerate(runs):
        frames = [(e[1], e[2]) for e in run[1] if e[0] == 'frame']
        sg = sighting_fit.sightings_against_truth(
            frames, run[2], cal, mount, ids, float(cfg['max_range']) if cfg else None, max_gap)
        sg['group'] = sg['id'] + 1000 * k
        parts.append(sg)
    return dict((key, np.concatenate([p[key] for p in parts])) for key in parts[0])


def _sighting_part(cfg, runs, max_gap, lines):
    """The sighting fit (appends to ``lines``); the estimated deviation polynomials or None."""
    sg = _sightings(cfg, runs, max_gap)
    if sg is None:
        lines.append('sightings: a run has no /ground_truth/markers (surveyed map): the '
                     'sighting noise is not estimated')
        return None
    along, across = sighting_fit.ray_errors(np.column_stack([sg['x'], sg['z']]),
                                            np.column_stack([sg['x_true'], sg['z_true']]))
    fit = sighting_fit.fit_sighting_noise(sg['x'], sg['z'], along, across, sg['t'],
                                          sg['group'])
    old = cfg['calibration'] if cfg else CalibrationModel.thesis_default().to_dict()
    lines.append('sightings: %d against the truth (%d landmarks)'
                 % (fit['n'], len(np.unique(sg['id']))))
    for axis, key, of in (('along', 'polyZ_dev', "|z'|"), ('across', 'polyX_dev', "|x'|")):
        f = fit[axis]
        lines.append('  %-6s robust shape %s (of %s); ML scale s2 %.2f (%d outliers); '
                     'correlation kappa %.1f (lags < %.1f s) -> factor %.2f'
                     % (axis, np.round(f['shape'], 5).tolist(), of, f['scale2'], f['outliers'],
                        f['kappa'], f['lag'], f['factor']))
        lines.append('  %-9s config %s  estimated %s' % (
            key, np.round(old[key], 5).tolist(), np.round(fit[key], 5).tolist()))
    return {'polyX_dev': fit['polyX_dev'], 'polyZ_dev': fit['polyZ_dev']}


def estimated_config(cfg, ekf_after, cal_after):
    """The runner config with the estimates in: a copy of ``cfg`` (or a bare one) whose
    ``ekf`` holds the odometry estimate and whose ``calibration`` the deviation estimate."""
    out = dict(cfg) if cfg else {}
    out['ekf'] = dict(out.get('ekf', {}), **ekf_after)
    if cal_after is not None:
        base = cfg['calibration'] if cfg else CalibrationModel.thesis_default().to_dict()
        out['calibration'] = dict(base, **cal_after)
        out['calibration']['description'] = (
            '%s; polyX_dev / polyZ_dev (sigma across / along the ray) estimated by '
            'estimate_noise' % str(base.get('description', 'calibration')).split(';')[0])
    return out


def report(args):
    """The report's text and the estimated runner config (see the module docstring)."""
    cfg = mrclam.load_config(args.config) if args.config else None
    ekf = dict(cfg['ekf']) if cfg else {}
    ekf['integrator_noise'] = 'velocity'
    before = merge_params(ekf)
    runs = []
    for path in args.bags:
        evs, truth, odom = _load(path)
        runs.append((path, evs, truth) + residuals(before, odom, truth, args.window,
                                                   args.max_gap))
    lines = []
    odo = _odometry_part(args, before, runs, lines)
    odo.update(integrator_noise='velocity',
               twist_noise_averaging=float(before['twist_noise_averaging']))
    cal = _sighting_part(cfg, runs, args.max_gap, lines)
    est = estimated_config(cfg, odo, cal)
    for path, evs, truth in ([run[:3] for run in runs] if args.ekf_nees else []):
        for label, c in (('config', cfg), ('estimated', est)):
            med, mean = _ekf_nees(c, evs, truth)
            lines.append('EKF pose NEES, %-9s median %.2f, mean %.2f (ideal 2.37, 3): %s'
                         % (label, med, mean, path))
    return '\n'.join(lines), est


def main(argv=None):
    """Entry point of ``scripts/estimate_noise``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        text, overrides = report(args)
    except (ValueError, IOError, OSError) as err:
        sys.stderr.write('estimate_noise: %s\n' % err)
        return 2
    print(text)
    if args.out:
        with open(args.out, 'w') as f:
            f.write('# estimate_noise %s\n' % ' '.join(sys.argv[1:] if argv is None else argv))
            f.write(''.join('# %s\n' % line for line in text.splitlines()))
            yaml.safe_dump(overrides, f, default_flow_style=None, sort_keys=False)
        print('written: %s' % args.out)
    return 0
