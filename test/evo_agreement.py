#!/usr/bin/env python3
"""Check the trajectory metrics of ar_markers_correction.evaluation against evo
(https://github.com/MichaelGrupp/evo).

    evo_agreement.py --evo-bin build_ws/venv-evo/bin [--work DIR] [--junit FILE] [--seed N]

Run by ``.ci/evo_check`` (the ``evo`` step of ``.ci/test_all``), which builds the venv with evo.
Not a pytest file: it needs evo's command-line tools. It writes TUM files of a seeded synthetic
trajectory pair with :func:`tum.write_tum`, runs ``evo_ape`` / ``evo_rpe`` on them with
``--save_results``, reads evo's ``stats.json`` (and its alignment matrix), computes the same
quantities with the package's metrics from the same files, and compares them to 1e-6 relative.

Comparisons (one JUnit test case each):
  ape_raw            evo_ape tum ref est                       vs ATE raw
  ape_aligned        evo_ape ... --align (SE(3) Umeyama, no scale) vs ATE SE(2)-aligned and
                     the alignment transform (planar data: SE(2) and SE(3) alignment agree)
  heading_raw        evo_ape ... -r angle_rad                  vs heading error (RMS, mean, max)
  heading_aligned    evo_ape ... -r angle_rad --align          vs heading error after alignment
  rpe_time_trans     evo_rpe ... --delta 10 --delta_unit f --all_pairs: evo has no time unit,
  rpe_time_rot       so 10 frames of the 10 Hz pair = 1 s (-r trans_part / -r angle_rad)
  rpe_dist_trans     evo_rpe ... --delta 1 --delta_unit m --all_pairs --pairs_from_reference
  rpe_dist_rot       (evo's default 10 % tolerance = metrics' default for distances)
  ape_interp_raw     a 10 Hz estimate at other stamps than a 50 Hz reference:
  ape_interp_aligned evo ``--sync_method interpolation`` vs metrics' association

Exit status: 0 all agree, 1 a disagreement, 2 evo could not be run (also recorded in the XML).
"""
import argparse
import io
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
import zipfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), 'src'))

from ar_markers_correction.evaluation import (  # noqa: E402
    alignment, association, errors, metrics, tum)
from ar_markers_correction.evaluation.rpe import rpe as relative_pose_error  # noqa: E402
from ar_markers_correction.filters.angles import wrap_angle  # noqa: E402

RTOL = 1e-6
ATOL = 1e-12
STATS = ('rmse', 'mean', 'median', 'std', 'min', 'max')


def synthetic_pair(seed, rate=10.0, duration=120.0, t0=1.6e9):
    """Truth on a wandering path; an estimate with a random-walk drift, then rigidly moved."""
    rng = np.random.RandomState(seed)
    n = int(round(duration * rate)) + 1
    t = t0 + np.arange(n) / rate
    s = np.arange(n) / rate
    v = 0.25 + 0.1 * np.sin(0.07 * s)
    w = 0.35 * np.sin(0.11 * s) + 0.2 * np.sin(0.031 * s + 1.0)
    yaw = np.cumsum(w) / rate
    x = np.cumsum(v * np.cos(yaw)) / rate
    y = np.cumsum(v * np.sin(yaw)) / rate
    truth = np.column_stack([x, y, wrap_angle(yaw)])
    drift = np.cumsum(rng.randn(n, 3) * [0.004, 0.004, 0.002], axis=0)
    est = truth + drift
    est = alignment.transform_poses(est, 0.3, [0.5, -0.2])
    return t, truth, est


def run_evo(tool, args, work, tag):
    """Run an evo tool with --save_results; return (stats dict, zip members dict of bytes)."""
    out = os.path.join(work, tag + '.zip')
    if os.path.exists(out):
        os.remove(out)
    cmd = [tool] + args + ['--save_results', out, '--no_warnings']
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       universal_newlines=True, timeout=300)
    if r.returncode != 0 or not os.path.exists(out):
        raise RuntimeError('%s failed (exit %d):\n%s' % (' '.join(cmd), r.returncode,
                                                         r.stdout[-3000:]))
    with zipfile.ZipFile(out) as z:
        members = dict((name, z.read(name)) for name in z.namelist())
    return json.loads(members['stats.json']), members, ' '.join(cmd)


def close(a, b):
    return abs(a - b) <= max(RTOL * abs(b), ATOL)


def compare(name, ours, evo, cmd):
    """A test-case dict: pairs (key, ours, evo) checked with :func:`close`."""
    rows, bad = [], []
    for key, mine, theirs in ours_vs(ours, evo):
        ok = close(mine, theirs)
        rel = abs(mine - theirs) / max(abs(theirs), ATOL)
        rows.append('%-8s metrics %.12g  evo %.12g  rel.diff %.1e%s'
                    % (key, mine, theirs, rel, '' if ok else '  <-- MISMATCH'))
        if not ok:
            bad.append(key)
    return {'name': name, 'cmd': cmd, 'rows': rows, 'failed': bad, 'error': None}


def ours_vs(ours, evo):
    for key in ours:
        yield key, float(ours[key]), float(evo[key])


def write_inputs(work, seed):
    """Write the two TUM pairs of the comparisons into ``work``; ``{name: path}``."""
    files = dict((k, os.path.join(work, k + '.tum')) for k in ('ref', 'est', 'ref50', 'est10'))
    t, truth, est = synthetic_pair(seed)
    tum.write_tum(files['ref'], t, truth)
    tum.write_tum(files['est'], t, est)
    # second pair: 50 Hz reference, 10 Hz estimate 7 ms off its stamps
    t50, truth50, _ = synthetic_pair(seed + 1, rate=50.0, duration=60.0)
    t10 = t50[5:-5:5] + 0.007
    at10 = association.interpolate_poses(t50, truth50, t10, 0.05)[0]
    est10 = alignment.transform_poses(at10 + np.cumsum(
        np.random.RandomState(seed).randn(t10.size, 3) * [0.01, 0.01, 0.003], axis=0),
        -0.4, [0.1, 0.3])
    tum.write_tum(files['ref50'], t50, truth50)
    tum.write_tum(files['est10'], t10, est10)
    return files


def our_numbers(files):
    """The package's metrics on exactly what evo reads (the TUM files of :func:`write_inputs`)."""
    tr, pr = tum.read_tum(files['ref'])
    te, pe = tum.read_tum(files['est'])
    a = association.associate(te, pe, tr, pr)
    out = {'raw': errors.ate(a.est, a.ref), 'aligned': errors.ate(a.est, a.ref, align=True)}
    theta = out['aligned']['alignment']['theta']
    out['h_raw'] = errors.heading_error(a.est, a.ref)
    out['h_al'] = errors.heading_error(a.est, a.ref, theta)
    out['r_t'] = relative_pose_error(a.t, a.est, a.ref, 1.0, 's')
    out['r_d'] = relative_pose_error(a.t, a.est, a.ref, 1.0, 'm')
    t50r, p50r = tum.read_tum(files['ref50'])
    t10r, p10r = tum.read_tum(files['est10'])
    out['interp'] = metrics.evaluate_trajectory(t10r, p10r, t50r, p50r, max_gap=0.05)
    return out


def evo_jobs(ape, rpe, files, n):
    """``[(name, evo tool, its arguments, our numbers, extra)]``: every comparison."""
    ref_f, est_f, ref50_f, est10_f = files['ref'], files['est'], files['ref50'], files['est10']

    def heading(h):
        return {'rmse': h['rms'], 'mean': h['mean_abs'], 'max': h['max_abs']}

    def stats(d):
        return dict((k, d[k]) for k in STATS)

    return [
        ('ape_raw', ape, ['tum', ref_f, est_f], stats(n['raw']), None),
        ('ape_aligned', ape, ['tum', ref_f, est_f, '--align'], stats(n['aligned']),
         'alignment'),
        ('heading_raw', ape, ['tum', ref_f, est_f, '-r', 'angle_rad'], heading(n['h_raw']),
         None),
        ('heading_aligned', ape, ['tum', ref_f, est_f, '-r', 'angle_rad', '--align'],
         heading(n['h_al']), None),
        ('rpe_time_trans', rpe, ['tum', ref_f, est_f, '-r', 'trans_part', '--delta', '10',
                                 '--delta_unit', 'f', '--all_pairs'],
         stats(n['r_t']['trans']), None),
        ('rpe_time_rot', rpe, ['tum', ref_f, est_f, '-r', 'angle_rad', '--delta', '10',
                               '--delta_unit', 'f', '--all_pairs'], stats(n['r_t']['rot']), None),
        ('rpe_dist_trans', rpe, ['tum', ref_f, est_f, '-r', 'trans_part', '--delta', '1',
                                 '--delta_unit', 'm', '--all_pairs', '--pairs_from_reference'],
         stats(n['r_d']['trans']), None),
        ('rpe_dist_rot', rpe, ['tum', ref_f, est_f, '-r', 'angle_rad', '--delta', '1',
                               '--delta_unit', 'm', '--all_pairs', '--pairs_from_reference'],
         stats(n['r_d']['rot']), None),
        ('ape_interp_raw', ape, ['tum', ref50_f, est10_f, '--sync_method', 'interpolation',
                                 '--t_max_diff', '0.02'], stats(n['interp']['ate_raw']), None),
        ('ape_interp_aligned', ape, ['tum', ref50_f, est10_f, '--sync_method', 'interpolation',
                                     '--t_max_diff', '0.02', '--align'],
         stats(n['interp']['ate_aligned']), None),
    ]


def run_case(job, work, n):
    """Run one comparison of :func:`evo_jobs`; its test-case dict (see :func:`compare`)."""
    name, tool, evo_args, ours, extra = job
    start = time.time()
    try:
        evo_stats, members, cmd = run_evo(tool, evo_args, work, name)
    except (RuntimeError, OSError, subprocess.TimeoutExpired, KeyError, ValueError) as err:
        return {'name': name, 'cmd': '', 'rows': [], 'failed': [], 'error': str(err),
                'time': time.time() - start}
    ours = dict(ours)
    theirs = dict(evo_stats)
    if extra == 'alignment':
        m = np.load(io.BytesIO(members['alignment_transformation_sim3.npy']))
        theirs['theta'] = math.atan2(m[1, 0], m[0, 0])
        theirs['tx'], theirs['ty'] = m[0, 3], m[1, 3]
        al = n['aligned']['alignment']
        ours['theta'] = al['theta']
        ours['tx'], ours['ty'] = al['tx'], al['ty']
    if name in ('rpe_time_trans', 'rpe_dist_trans'):
        n_evo = np.load(io.BytesIO(members['error_array.npy'])).size
        ours['n_pairs'] = (n['r_t'] if name == 'rpe_time_trans' else n['r_d'])['n_pairs']
        theirs['n_pairs'] = n_evo
    if name == 'ape_interp_raw':
        ours['n'] = n['interp']['n_associated']
        theirs['n'] = np.load(io.BytesIO(members['error_array.npy'])).size
    case = compare(name, ours, theirs, cmd)
    case['time'] = time.time() - start
    return case


def print_cases(cases):
    """Print every case and the summary line; the number of cases that did not pass."""
    n_fail = 0
    for c in cases:
        status = 'ERROR' if c['error'] else ('FAIL' if c['failed'] else 'PASS')
        n_fail += status != 'PASS'
        print('[%s] evo %s  (%.1f s)' % (status, c['name'], c['time']))
        print('    %s' % c['cmd'])
        for r in c['rows']:
            print('    ' + r)
        if c['error']:
            print('    ' + c['error'].replace('\n', '\n    '))
    print('evo agreement: %d of %d comparisons agree to %.0e relative'
          % (len(cases) - n_fail, len(cases), RTOL))
    return n_fail


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--evo-bin', required=True, help='directory with evo_ape and evo_rpe')
    ap.add_argument('--work', default=None, help='scratch directory (default: a temporary one)')
    ap.add_argument('--junit', default=None, help='write a JUnit XML file here')
    ap.add_argument('--seed', type=int, default=7)
    args = ap.parse_args(argv)
    work = args.work or tempfile.mkdtemp(prefix='evo_agreement_')
    if not os.path.isdir(work):
        os.makedirs(work)
    files = write_inputs(work, args.seed)
    numbers = our_numbers(files)
    jobs = evo_jobs(os.path.join(args.evo_bin, 'evo_ape'), os.path.join(args.evo_bin, 'evo_rpe'),
                    files, numbers)
    cases = [run_case(job, work, numbers) for job in jobs]
    n_fail = print_cases(cases)
    if args.junit:
        write_junit(args.junit, cases)
    if any(c['error'] for c in cases):
        return 2
    return 1 if n_fail else 0


def write_junit(path, cases):
    suite = ET.Element('testsuite', name='evo', tests=str(len(cases)),
                       failures=str(sum(1 for c in cases if c['failed'] and not c['error'])),
                       errors=str(sum(1 for c in cases if c['error'])),
                       time='%.3f' % sum(c['time'] for c in cases))
    for c in cases:
        case = ET.SubElement(suite, 'testcase', classname='evo_agreement', name=c['name'],
                             time='%.3f' % c['time'])
        out = ET.SubElement(case, 'system-out')
        out.text = c['cmd'] + '\n' + '\n'.join(c['rows'])
        if c['error']:
            ET.SubElement(case, 'error', message='evo did not run').text = c['error']
        elif c['failed']:
            ET.SubElement(case, 'failure', message='metrics and evo disagree on %s'
                          % ', '.join(c['failed'])).text = '\n'.join(c['rows'])
    root = ET.Element('testsuites')
    root.append(suite)
    ET.ElementTree(root).write(path, encoding='utf-8', xml_declaration=True)


if __name__ == '__main__':
    sys.exit(main())
