"""The main job on the bundled default data (``make demo``).

For each bundled run (the thesis' two worlds, seeded simulations) it

1. generates the input bag with the simulator (cached in ``build_ws/demo/``: a bag is rebuilt
   only when its world file, the simulator or the bag writer changed);
2. replays it with ``rosbag play --clock`` through ``launch/corrector.launch`` on a private
   roscore (rviz too when a display exists), once with the world's own sensor setting and once
   with the comparison setting (``bundled.variants``: for the biased world the correction off),
   recording the outputs;
3. evaluates each recording against the truth (``scripts/evaluate``'s functions) and prints a
   table: ATE of the noisy odometry and of EKF-SLAM, the landmark map error, the average NEES,
   and the corrector's effect; each run's report, TUM files and the Figure-10.4-like plot are
   written next to its bags, and a summary to ``build_ws/demo/report.md``;
4. runs the same input offline with smoothing (``run_offline --smooth``: the whole run
   re-estimated from all its data, ``ar_markers_correction.core.smoother``) and adds its ATE and
   map error to the table (``--no-smoothing`` skips it).

    demo [--rate 3] [--runs cirs_real,gazebo_sim] [--out build_ws/demo] [--rviz auto|on|off]
         [--no-comparison]
"""
import argparse
import glob
import hashlib
import json
import os
import time

from ar_markers_correction.datasets.bundled import EKF_SIM_PARAMS, RUNS, variants
from ar_markers_correction.paths import SOURCE_ROOT as ROOT


def _digest(paths, extra):
    """12 hex digits of the SHA-1 of ``extra`` (JSON) and of the files ``paths``."""
    h = hashlib.sha1(json.dumps(extra, sort_keys=True).encode())
    for p in paths:
        with open(p, 'rb') as f:
            h.update(f.read())
    return h.hexdigest()[:12]


def _sources(module):
    """The Python files of ``module``'s package (what a cached input bag depends on)."""
    folder = os.path.dirname(os.path.abspath(module.__file__))
    return sorted(glob.glob(os.path.join(folder, '*.py')))


def make_bag(run, out_dir):
    """The run's input bag, from the cache when its inputs did not change.

    The cache key covers the world file, the simulator's package (``sim/``), the bag writer
    (``tools/sim_bag.py``), the thesis' calibration, the seed and the laps.
    """
    from ar_markers_correction.sim import simulator
    from ar_markers_correction.sim.world import load_world
    from ar_markers_correction.tools import sim_bag
    from ar_markers_correction.tools.replay import progress_bar
    world_path = os.path.join(ROOT, run['world'])
    world = load_world(world_path)
    deps = ([world_path] + _sources(simulator) + [os.path.abspath(sim_bag.__file__),
            os.path.join(ROOT, 'config/calibration_thesis.yaml')])
    key = _digest(deps, {'seed': run['seed'], 'laps': run['laps']})
    bag = os.path.join(out_dir, '%s_seed%d_%s.bag' % (run['name'], run['seed'], key))
    sim = simulator.simulate(world, seed=run['seed'], laps=run['laps'])
    if not os.path.exists(bag):
        tmp = bag + '.tmp'
        sim_bag.write_bag(sim, tmp, progress_bar('simulating %s' % run['name']))
        os.rename(tmp, bag)
    else:
        print('  %-28s cached: %s' % ('simulating %s' % run['name'], os.path.relpath(bag, ROOT)))
    return bag, world, sim, sim_bag.mount_args(sim)


def replay_run(run, bag, world, mount, variant, out_dir, rate, rviz, duration):
    """Replay ``bag`` through ``corrector.launch`` with one sensor setting ``variant``;
    returns ``(output bag, run directory, replay info)``."""
    from ar_markers_correction.tools.replay import progress_bar, replay
    label, calibration, correction = variant
    tag = label.replace(' ', '_')
    rdir = os.path.join(out_dir, run['name'], tag)
    os.makedirs(rdir, exist_ok=True)
    out_bag = os.path.join(rdir, 'output.bag')
    args = dict(mount)
    args.update({'noise_seed': run['noise_seed'], 'correction': 'true' if correction else 'false',
                 'calibration_file': os.path.join(ROOT, calibration),
                 'ekf_params': os.path.join(ROOT, EKF_SIM_PARAMS),
                 'accepted_ids': '[%s]' % ', '.join(str(i) for i in world.accepted_ids),
                 'rviz': 'true' if rviz else 'false'})
    info = replay(bag, out_bag, args, rate=rate, log_dir=rdir,
                  progress=progress_bar('replay %s, %s' % (run['name'], label)),
                  duration=duration)
    return out_bag, rdir, info


def evaluate(out_bag, rdir, world_path):
    """The evaluation report of a replay's recording (report, TUM files and plot in ``rdir``)."""
    from ar_markers_correction.tools.evaluate import evaluate_bag
    label = '/'.join(os.path.normpath(rdir).split(os.sep)[-2:])   # <run>/<setting>
    return evaluate_bag(out_bag, world=world_path, out_dir=rdir, plot=True, label=label)


def smooth_run(run, bag, world, mount, out_dir):
    """The run's own setting through the offline runner with smoothing; its evaluation."""
    from ar_markers_correction.datasets.bundled import ekf_sim_params
    from ar_markers_correction.tools.evaluate import evaluate_bag
    from ar_markers_correction.tools.offline import run_bag
    from ar_markers_correction.tools.replay import progress_bar
    label, calibration, correction = variants(run)[0]
    rdir = os.path.join(out_dir, run['name'], 'smoothed')
    os.makedirs(rdir, exist_ok=True)
    out_bag = os.path.join(rdir, 'output.bag')
    run_bag(bag, out_bag, progress=progress_bar('offline + smoothing %s' % run['name']),
            seed=run['noise_seed'], correction=correction,
            calibration_file=os.path.join(ROOT, calibration), ekf_params=ekf_sim_params(),
            accepted_ids=list(world.accepted_ids), mount_args=mount, smooth=True)
    return evaluate_bag(out_bag, estimate_topic='/turtlebotEKF/pose_smoothed',
                        map_topic='/turtlebotEKF/map_smoothed',
                        world=os.path.join(ROOT, run['world']), out_dir=rdir, plot=True), rdir


def summary_rows(name, rep_on, rep_off, other_label, rep_smooth=None):
    """One row of the summary table (a dict) from a run's evaluation reports: its own setting
    (``rep_on``), the comparison (``rep_off``, or None) and the smoothed run (or None)."""
    def traj(rep, key):
        return (rep['trajectories'] or {}).get(key) or {}

    def ate(t):
        return t.get('ate_raw', {}).get('rmse', float('nan')) if t else float('nan')
    est_on, odo = traj(rep_on, 'estimate'), traj(rep_on, 'odom')
    est_off = traj(rep_off, 'estimate') if rep_off else {}
    m_on = rep_on.get('map') or {}
    m_off = (rep_off or {}).get('map') or {}
    nees = est_on.get('nees', {}) if est_on else {}
    return {
        'run': name,
        'odom_ate': ate(odo),
        'ekf_ate': ate(est_on),
        'ekf_ate_aligned': est_on.get('ate_aligned', {}).get('rmse', float('nan')),
        'ratio': ate(est_on) / ate(odo) if ate(odo) else float('nan'),
        'map_rmse': m_on.get('rmse_raw', float('nan')),
        'landmarks': '%s/%s' % (m_on.get('n_landmarks', 0), m_on.get('n_true', 0)),
        'nees_mean': nees.get('mean', float('nan')),
        'nees_median': nees.get('median', float('nan')),
        'ekf_ate_corr_off': ate(est_off),
        'map_rmse_corr_off': m_off.get('rmse_raw', float('nan')),
        'other': other_label,
        'smoothed_ate': ate(traj(rep_smooth, 'estimate')) if rep_smooth else float('nan'),
        'smoothed_map_rmse': ((rep_smooth or {}).get('map') or {}).get('rmse_raw', float('nan')),
    }


#: One line of the summary table (the columns of :func:`format_rows`).
ROW_FORMAT = ('| %s | %.3f m | %.3f m | %.2f | %.3f m | %.3f m | %s | %.2f | %.2f | %s '
              '| %.3f m | %.3f m | %.3f m | %.3f m |')


def format_rows(rows):
    """The summary rows (:func:`summary_rows`) as a Markdown table, header included."""
    head = ('run', 'odom ATE', 'EKF ATE', 'EKF/odom', 'EKF ATE al.', 'map RMSE', 'found',
            'NEES mean', 'NEES med', 'comparison', 'its EKF ATE', 'its map RMSE',
            'smoothed ATE', 'smoothed map RMSE')
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in rows:
        lines.append(ROW_FORMAT % (
            r['run'], r['odom_ate'], r['ekf_ate'], r['ratio'], r['ekf_ate_aligned'],
            r['map_rmse'], r['landmarks'], r['nees_mean'], r['nees_median'], r['other'],
            r['ekf_ate_corr_off'], r['map_rmse_corr_off'], r['smoothed_ate'],
            r['smoothed_map_rmse']))
    return '\n'.join(lines)


def build_parser():
    """The argument parser of ``demo``."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--rate', type=float, default=3.0, help='rosbag play rate (default 3)')
    ap.add_argument('--runs', default=','.join(r['name'] for r in RUNS))
    ap.add_argument('--out', default=os.path.join(ROOT, 'build_ws', 'demo'))
    ap.add_argument('--rviz', choices=('auto', 'on', 'off'), default='auto')
    ap.add_argument('--no-comparison', action='store_true',
                    help="skip the replay with the other sensor setting (bundled.variants)")
    ap.add_argument('--no-smoothing', action='store_true',
                    help='skip the offline run with smoothing')
    return ap


def run_one(run, args, rviz, details):
    """Simulate, replay, evaluate (and smooth) one bundled run; its summary row.

    ``details`` gets one ``(run name, label, run directory)`` per output.
    """
    bag, world, sim, mount = make_bag(run, args.out)
    reports = []
    for variant in variants(run)[:1 if args.no_comparison else 2]:
        out_bag, rdir, _ = replay_run(run, bag, world, mount, variant, args.out,
                                      args.rate, rviz, float(sim.t[-1] - sim.t[0]))
        reports.append(evaluate(out_bag, rdir, os.path.join(ROOT, run['world'])))
        details.append((run['name'], variant[0], rdir))
    rep_smooth = None
    if not args.no_smoothing:
        rep_smooth, rdir = smooth_run(run, bag, world, mount, args.out)
        details.append((run['name'], 'smoothed (offline)', rdir))
    return summary_rows(run['name'], reports[0], reports[1] if len(reports) > 1 else None,
                        variants(run)[1][0], rep_smooth)


def write_report(out_dir, table, rows, details):
    """``report.md`` (the table, its legend, the run directories) and ``summary.json`` in
    ``out_dir``; returns the path of ``report.md``."""
    report_md = os.path.join(out_dir, 'report.md')
    with open(report_md, 'w') as f:
        f.write('# ar_markers_correction demo\n\n%s\n\n' % table)
        f.write('ATE: raw RMSE against the truth (/odom); "al." after SE(2) alignment. '
                'NEES: mean and median of the pose NEES over the run (ideal 3). Comparison: '
                'the same run and noise with the other sensor setting (cirs_real: the '
                'corrector\'s bias surfaces off; gazebo_sim: the thesis\' surfaces applied '
                'where there is no bias). Smoothed: the run\'s own setting through the offline '
                'runner with smoothing (every pose from all the data; `run_offline --smooth`).'
                '\n\n')
        for name, label, rdir in details:
            f.write('- %s, %s: `%s` (report.json, plot.png, trajectory_*.tum)\n'
                    % (name, label, os.path.relpath(rdir, out_dir)))
    with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
        json.dump(rows, f, indent=1)
    return report_md


def main(argv=None):
    """Entry point of scripts/demo (``argv``: the arguments, default ``sys.argv[1:]``);
    returns the exit status."""
    ap = build_parser()
    args = ap.parse_args(argv)
    rviz = {'on': True, 'off': False}.get(args.rviz, bool(os.environ.get('DISPLAY')))
    os.makedirs(args.out, exist_ok=True)
    wanted = args.runs.split(',')
    runs = [r for r in RUNS if r['name'] in wanted]
    if not runs:
        ap.error('no such run in %s' % [r['name'] for r in RUNS])
    t0 = time.time()
    print('ar_markers_correction demo: %d runs, replay at %.1fx, rviz %s; output in %s'
          % (len(runs), args.rate, 'on' if rviz else 'off (no display)', args.out))
    rows, details = [], []
    for run in runs:
        rows.append(run_one(run, args, rviz, details))
    table = format_rows(rows)
    report_md = write_report(args.out, table, rows, details)
    print()
    print(table)
    print()
    for name, label, rdir in details:
        print('  %s, %s: %s/plot.png' % (name, label, rdir))
    print('summary: %s  (%.0f s)' % (report_md, time.time() - t0))
    return 0
