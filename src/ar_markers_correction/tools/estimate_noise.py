"""``estimate_noise``: the odometry noise of a recorded run with a ground truth, as EKF YAML.

    estimate_noise RUN.bag [RUN2.bag ...] [--config config/mrclam.yaml] [--window 1.0]
                   [--out noise.yaml] [--ekf-nees]

RUN.bag has our topics (``/odom``; markers on ``/ar_detector/ar_markers``) and the truth on
``/ground_truth/odom`` (nav_msgs/Odometry: motion capture, or poses surveyed against a marker
map); ``scripts/mrclam_to_bag`` writes such bags. The odometry is cut into windows of
``--window`` s; the true increment of each window (in its start frame) against the
odometry's as the EKF integrates it (the config's ``ekf`` options: hold, delay, scale) gives
the residuals, and the maximum-likelihood ``twist_sigma_linear`` / ``twist_sigma_constant`` of
the ``integrator_noise: velocity`` model (:mod:`calibration.noise_fit`). Printed: the
estimate beside the config's values, the increment NEES (3 dof, ideal 3; per axis, ideal 1)
with each, and with ``--ekf-nees`` the EKF's pose NEES over each run (the whole pipeline,
the config's sensor model) with each. Several bags (runs of one robot) are pooled.
``--out`` writes the ``ekf`` overrides to paste into the config (or pass as ``ekf_params``).

The sighting noise (the camera's σ along / across the line of sight) comes from the same
kind of data by ``scripts/fit_calibration`` (a surveyed marker) or, for MRCLAM,
``scripts/mrclam_to_bag --fit-sensor-model``.
"""
import argparse
import sys

import numpy as np
import yaml

from ar_markers_correction.calibration import noise_fit
from ar_markers_correction.core.pipeline import merge_params
from ar_markers_correction.datasets import mrclam, mrclam_motion

KEYS = ('integrator_noise', 'twist_sigma_linear', 'twist_sigma_constant',
        'twist_noise_averaging')


def build_parser():
    ap = argparse.ArgumentParser(prog='estimate_noise', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bags', nargs='+', metavar='bag')
    ap.add_argument('--config', default=None, help='runner config with an ekf section '
                    '(config/mrclam.yaml); default: the EKF defaults')
    ap.add_argument('--window', type=float, default=1.0, help='s per window (default 1.0)')
    ap.add_argument('--max-gap', type=float, default=0.2,
                    help='s, windows with a longer truth gap are left out (default 0.2)')
    ap.add_argument('--out', help='write the estimated ekf overrides (YAML) here')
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


def _ekf_nees(cfg, ekf, evs, truth):
    args = mrclam.runner_args(cfg) if cfg else {'noise': False}
    args['ekf_params'] = ekf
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


def report(args):
    cfg = mrclam.load_config(args.config) if args.config else None
    ekf = dict(cfg['ekf']) if cfg else {}
    ekf['integrator_noise'] = 'velocity'
    before = merge_params(ekf)
    runs = []
    for path in args.bags:
        evs, truth, odom = _load(path)
        runs.append((path, evs, truth) + residuals(before, odom, truth, args.window,
                                                   args.max_gap))
    r = np.concatenate([run[5][run[4]] for run in runs])
    S = np.concatenate([run[6][run[4]] for run in runs])
    tau = float(before['twist_noise_averaging'])
    lin, const = noise_fit.fit_odometry_noise(r, S, tau)
    after = dict(ekf, twist_sigma_linear=lin, twist_sigma_constant=const)
    lines = ['%s: %d windows of %.2f s (%d left out: truth gaps)'
             % (' '.join(args.bags), len(r), args.window,
                sum(int((~run[4]).sum()) for run in runs)),
             '                      config            estimated']
    for name in ('twist_sigma_linear', 'twist_sigma_constant'):
        lines.append('%-21s %-17s %s' % (name, np.round(before[name], 4).tolist(),
                                         np.round(after[name], 4).tolist()))
    nees = {}
    for label, p in (('config', before), ('estimated', merge_params(after))):
        cov = np.concatenate([mrclam_motion.preintegrate(run[7], run[3], p)[1][run[4]]
                              for run in runs])
        n = noise_fit.increment_nees(r, cov)
        nees[label] = (float(np.mean(n)), float(np.median(n)),
                       noise_fit.axis_nees(r, cov).tolist())
    for label, (mean, med, axes) in nees.items():
        lines.append('increment NEES, %-9s mean %.2f, median %.2f (ideal 3, 2.37); per axis '
                     'x %.2f, y %.2f, yaw %.2f (ideal 1)' % ((label, mean, med) + tuple(axes)))
    for path, evs, truth in ([run[:3] for run in runs] if args.ekf_nees else []):
        for label, p in (('config', ekf), ('estimated', after)):
            med, mean = _ekf_nees(cfg, p, evs, truth)
            lines.append('EKF pose NEES, %-9s median %.2f, mean %.2f (ideal 2.37, 3): %s'
                         % (label, med, mean, path))
    return '\n'.join(lines), dict((k, after[k]) for k in KEYS if k in after)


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
        overrides['twist_noise_averaging'] = float(merge_params(overrides)['twist_noise_averaging'])
        with open(args.out, 'w') as f:
            f.write('# estimate_noise %s\n' % ' '.join(sys.argv[1:] if argv is None else argv))
            f.write(''.join('# %s\n' % line for line in text.splitlines()))
            yaml.safe_dump({'ekf': overrides}, f, default_flow_style=None)
        print('written: %s' % args.out)
    return 0
