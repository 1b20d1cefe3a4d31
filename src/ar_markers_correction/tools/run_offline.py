"""Run a bag through the whole pipeline without a roscore, in stamp order, fast.

    run_offline IN.bag OUT.bag [--seed 1] [--no-correction] [--calibration FILE]
                [--ekf-params YAML] [--accepted-ids 16,17,...] [--no-noise]
                [--smooth [--key-spacing 1.0]]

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
import time

import yaml

from ar_markers_correction.tools.offline import run_bag
from ar_markers_correction.tools.replay import progress_bar


def build_parser():
    """The argument parser of ``run_offline``."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('in_bag')
    ap.add_argument('out_bag')
    ap.add_argument('--seed', type=int, default=1, help="odomNoise's seed")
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


def main(argv=None):
    """Entry point of scripts/run_offline (``argv``: the arguments, default ``sys.argv[1:]``);
    returns the exit status."""
    args = build_parser().parse_args(argv)
    ekf = {}
    if args.ekf_params:
        with open(args.ekf_params) as f:
            ekf = yaml.safe_load(f) or {}
    ids = [int(i) for i in args.accepted_ids.split(',')] if args.accepted_ids else None
    t0 = time.time()
    res = run_bag(args.in_bag, args.out_bag, progress=progress_bar('offline run'),
                  seed=args.seed, correction=not args.no_correction, noise=not args.no_noise,
                  calibration_file=args.calibration, ekf_params=ekf, accepted_ids=ids,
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
