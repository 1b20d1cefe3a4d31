"""Run a bag through the whole pipeline without a roscore, in stamp order, fast.

    run_offline IN.bag OUT.bag [--world config/worlds/W.yaml] [--noise-seed 1]
                [--no-correction] [--calibration FILE] [--ekf-params YAML]
                [--accepted-ids 16,17,...] [--no-noise] [--smooth [--key-spacing 1.0]]

With --world the world's accepted_ids, calibration and EKF overrides (its ``corrector``
section) are the defaults; the options given override them. Without it the defaults are the
robot's (ids 16..23, the thesis' calibration), and a warning names the bag's true markers
(/ground_truth/markers) that those ids would drop.

OUT.bag has the topics of a live replay (/odom, /odomNoise, /correctedPosition,
/turtlebotEKF/pose, /turtlebotEKF/map, /ground_truth/markers): evaluate it with
scripts/evaluate. With --smooth the whole run is also re-estimated from all its data at the end
(ar_markers_correction.core.smoother) and written as /turtlebotEKF/pose_smoothed and
/turtlebotEKF/map_smoothed:
    evaluate OUT.bag --estimate-topic /turtlebotEKF/pose_smoothed \\
        --map-topic /turtlebotEKF/map_smoothed
See ar_markers_correction.tools.offline for what it does and how it relates to a
live `rosbag play --clock` through corrector.launch.
"""
import argparse
import sys
import time

import yaml

from ar_markers_correction.core.pipeline_runner import DEFAULT_ACCEPTED_IDS
from ar_markers_correction.datasets.bundled import world_settings
from ar_markers_correction.tools.offline import run_bag
from ar_markers_correction.tools.replay import progress_bar


def build_parser():
    """The argument parser of ``run_offline``."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('in_bag')
    ap.add_argument('out_bag')
    ap.add_argument('--world', help='world YAML the bag was simulated in (its ids, calibration '
                    'and EKF overrides as defaults)')
    ap.add_argument('--noise-seed', '--seed', type=int, default=1, dest='seed',
                    help="odomNoise's seed (--seed: its deprecated name)")
    ap.add_argument('--no-correction', action='store_true', help='bias surfaces off')
    ap.add_argument('--no-noise', action='store_true', help='no odomNoise: the EKF reads /odom')
    ap.add_argument('--calibration', default='', help='calibration YAML (default: the thesis)')
    ap.add_argument('--ekf-params', default='', help='YAML of EKF parameter overrides')
    ap.add_argument('--accepted-ids', default='', help='comma-separated ids (default 16..23)')
    ap.add_argument('--smooth', action='store_true',
                    help='also write the smoothed trajectory and map (all the data)')
    ap.add_argument('--key-spacing', type=float, default=1.0,
                    help='s, longest interval between two key poses of the smoother')
    return ap


def warn_dropped_markers(bag_path, ids, topic='/ground_truth/markers'):
    """Warn (stderr) when the bag's true markers have ids outside ``ids`` (None: the
    corrector's defaults); returns those ids."""
    import rosbag
    accepted = set(DEFAULT_ACCEPTED_IDS if ids is None else ids)
    true_ids = set()
    with rosbag.Bag(bag_path) as bag:
        for _, msg, _ in bag.read_messages([topic]):
            true_ids.update(int(getattr(m, 'id', -1)) for m in getattr(msg, 'markers', []))
    dropped = sorted(true_ids - accepted)
    if dropped:
        sys.stderr.write('run_offline: WARNING: the bag\'s true markers %s are not in the '
                         'accepted ids %s: give --world (the world file it was simulated in) '
                         'or --accepted-ids\n' % (dropped, sorted(accepted)))
    return dropped


def main(argv=None):
    """Entry point of scripts/run_offline (``argv``: the arguments, default ``sys.argv[1:]``);
    returns the exit status."""
    args = build_parser().parse_args(argv)
    world = world_settings(args.world) if args.world else {}
    ekf = world.get('ekf_params', {})
    if args.ekf_params:
        with open(args.ekf_params) as f:
            ekf = yaml.safe_load(f) or {}
    ids = ([int(i) for i in args.accepted_ids.split(',')] if args.accepted_ids
           else world.get('accepted_ids'))
    if not args.world:
        warn_dropped_markers(args.in_bag, ids)
    t0 = time.time()
    res = run_bag(args.in_bag, args.out_bag, progress=progress_bar('offline run'),
                  seed=args.seed, correction=not args.no_correction, noise=not args.no_noise,
                  calibration_file=args.calibration or world.get('calibration_file', ''),
                  ekf_params=ekf, accepted_ids=ids,
                  smooth=args.smooth, smoother_key_spacing=args.key_spacing)
    span = res['t'][-1] - res['t'][0] if len(res['t']) else 0.0
    wall = time.time() - t0
    print('%s: %.1f s of data in %.1f s (%.0fx real time), %d landmarks; %s'
          % (args.out_bag, span, wall, span / wall if wall else 0, len(res['landmarks']),
             ', '.join('%s=%d' % kv for kv in res['counters'].items() if kv[1])))
    if 'smoothed' in res:
        st = res['smoothed'].stats
        print('smoothed: %d keys, %d landmarks, %d sightings (%d outside the gate), %d gate rounds'
              % (st['keys'], st['landmarks'], st['sightings'], st['dropped'], len(st['rounds'])))
    return 0
