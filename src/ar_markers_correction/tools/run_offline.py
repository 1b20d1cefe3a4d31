"""Run a bag through the whole pipeline without a roscore, in stamp order, fast.

    run_offline IN.bag OUT.bag [--config FILE] [--world config/worlds/W.yaml]
                [--noise-seed 1] [--no-correction] [--calibration FILE] [--ekf-params YAML]
                [--accepted-ids 16,17,...] [--max-range M] [--no-noise]
                [--smooth [--key-spacing 1.0]]

Settings, each from the first of: the command-line option, the ``--config`` file, the
``--world`` file, the defaults (the robot's: ids 16..23, the thesis' calibration, odomNoise on;
without a world or config a warning names the bag's true markers, /ground_truth/markers,
that those ids would drop). The config file holds every runner setting (all keys optional;
``config/mrclam.yaml`` is one)::

    world: config/worlds/W.yaml     # its ids, calibration and EKF overrides (paths below
                                    # and here: relative to this file, else to the cwd)
    noise: true                     # false: no odomNoise, the EKF reads /odom
    noise_seed: 1
    correction: true                # false: bias surfaces off
    calibration: FILE or {polyX: ..., polyZ: ..., polyX_dev: ..., ...}   (CalibrationModel)
    accepted_ids: [16, 17, ...]
    max_range: 4.5                  # m, the corrector's
    mount: {cam_x: 0.1, cam_y: 0.0, cam_z: 0.2, cam_yaw: ..., cam_pitch: ..., cam_roll: ...}
    ekf: FILE or {name: value, ...} # EKF parameter overrides (docs/parameters.md)
    smooth: false
    key_spacing: 1.0
    map_period: 0.5                 # s between two maps of an unchanged landmark set

OUT.bag has the topics of a live replay (/odom, /odomNoise, /correctedPosition,
/turtlebotEKF/pose, /turtlebotEKF/map) and the input's /ground_truth/* topics: evaluate it
with scripts/evaluate (it takes /ground_truth/odom as the truth when there is one). With
--smooth the whole run is also re-estimated from all its data at the end
(ar_markers_correction.core.smoother) and written as /turtlebotEKF/pose_smoothed and
/turtlebotEKF/map_smoothed:
    evaluate OUT.bag --estimate-topic /turtlebotEKF/pose_smoothed \\
        --map-topic /turtlebotEKF/map_smoothed
See ar_markers_correction.tools.offline for what it does and how it relates to a
live `rosbag play --clock` through corrector.launch.
"""
import argparse
import gc
import os
import sys
import time

import yaml

from ar_markers_correction.core.pipeline_runner import DEFAULT_ACCEPTED_IDS
from ar_markers_correction.datasets.bundled import world_settings
from ar_markers_correction.tools.offline import read_topic, run_bag
from ar_markers_correction.tools.replay import progress_bar


#: Settings of a run and their defaults (the robot's).
DEFAULTS = {'noise': True, 'noise_seed': 1, 'correction': True, 'calibration': '',
            'accepted_ids': None, 'max_range': 4.5, 'mount': None, 'ekf': {}, 'smooth': False,
            'key_spacing': 1.0, 'map_period': 0.5}


def build_parser():
    """The argument parser of ``run_offline`` (an option not given is None: the config,
    world or default value is used)."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('in_bag')
    ap.add_argument('out_bag')
    ap.add_argument('--config', help='YAML holding the runner settings (see above)')
    ap.add_argument('--world', help='world YAML the bag was simulated in (its ids, calibration '
                    'and EKF overrides as defaults)')
    ap.add_argument('--noise-seed', '--seed', type=int, dest='noise_seed',
                    help="odomNoise's seed (--seed: its deprecated name)")
    ap.add_argument('--no-correction', action='store_const', const=False, dest='correction',
                    help='bias surfaces off')
    ap.add_argument('--no-noise', action='store_const', const=False, dest='noise',
                    help='no odomNoise: the EKF reads /odom')
    ap.add_argument('--calibration', help='calibration YAML (default: the thesis)')
    ap.add_argument('--ekf-params', dest='ekf', help='YAML of EKF parameter overrides')
    ap.add_argument('--accepted-ids', help='comma-separated ids (default 16..23)')
    ap.add_argument('--max-range', type=float, help='m, the corrector\'s (default 4.5)')
    ap.add_argument('--smooth', action='store_const', const=True,
                    help='also write the smoothed trajectory and map (all the data)')
    ap.add_argument('--key-spacing', type=float,
                    help='s, longest interval between two key poses of the smoother')
    return ap


def _path(value, base):
    """A file setting: relative paths against ``base`` (the config file's folder) when the
    file is there, else as given."""
    if isinstance(value, str) and value and not os.path.isabs(value) and base:
        there = os.path.join(base, value)
        if os.path.exists(there):
            return there
    return value


def _read_yaml(path):
    with open(path) as f:
        return yaml.safe_load(f) or {}


def settings(args):
    """The run's settings (:data:`DEFAULTS` keys): options > config > world > defaults."""
    out = dict(DEFAULTS)
    config, base = {}, ''
    if args.config:
        config = _read_yaml(args.config)
        if not isinstance(config, dict):
            raise ValueError('%s: a mapping of runner settings expected' % args.config)
        unknown = sorted(set(config) - set(DEFAULTS) - {'world', 'description'})
        if unknown:
            raise ValueError('%s: unknown setting(s) %s (known: %s)' % (
                args.config, ', '.join(unknown), ', '.join(sorted(DEFAULTS) + ['world'])))
        base = os.path.dirname(os.path.abspath(args.config))
    world = args.world or _path(config.get('world'), base)
    if world:
        w = world_settings(world)
        out.update(calibration=w['calibration_file'], accepted_ids=w['accepted_ids'],
                   ekf=w['ekf_params'])
    out.update((k, _path(v, base) if k in ('calibration', 'ekf') else v)
               for k, v in config.items() if k in DEFAULTS)
    options = ('noise', 'noise_seed', 'correction', 'calibration', 'ekf', 'max_range', 'smooth',
               'key_spacing')
    given = dict((k, getattr(args, k)) for k in options if getattr(args, k) is not None)
    if args.accepted_ids:
        given['accepted_ids'] = [int(i) for i in args.accepted_ids.split(',')]
    out.update(given)
    if isinstance(out['ekf'], str):
        out['ekf'] = _read_yaml(out['ekf']) if out['ekf'] else {}
    out['world'] = world
    return out


def warn_dropped_markers(bag_path, ids, topic='/ground_truth/markers'):
    """Warn (stderr) when the bag's true markers have ids outside ``ids`` (None: the
    corrector's defaults); returns those ids."""
    accepted = set(DEFAULT_ACCEPTED_IDS if ids is None else ids)
    true_ids = set()
    for msg in read_topic(bag_path, topic):
        true_ids.update(int(getattr(m, 'id', -1)) for m in getattr(msg, 'markers', []))
    dropped = sorted(true_ids - accepted)
    if dropped:
        sys.stderr.write('run_offline: WARNING: the bag\'s true markers %s are not in the '
                         'accepted ids %s: give --world (the world file it was simulated in) '
                         'or --accepted-ids\n' % (dropped, sorted(accepted)))
    return dropped


#: Allocations between two young-generation collections of a batch run (Python's default: 700).
BATCH_GC_THRESHOLD = 10000


def batch_gc():
    """Tune Python's cyclic garbage collector for one batch run: the objects alive now (the
    modules, the messages' classes) are frozen out of its scans, and it scans the young
    objects every :data:`BATCH_GC_THRESHOLD` allocations instead of 700. A run allocates
    millions of small short-lived tuples, lists and floats and makes almost no reference
    cycles, so the default scans ~100 times per second of data for nothing; the run's peak
    memory is the same (cirs_real: 67 MB either way, measured), its CPU a few per cent less
    (``bench/filter_cost``). Called by ``scripts/run_offline`` before :func:`main`, in the
    command line's own process only: a caller of :func:`main` (the tests), the library and the
    nodes keep the interpreter's settings."""
    gc.freeze()
    gc.set_threshold(BATCH_GC_THRESHOLD, *gc.get_threshold()[1:])


def main(argv=None):
    """Entry point of scripts/run_offline (``argv``: the arguments, default ``sys.argv[1:]``);
    returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        cfg = settings(args)
    except (ValueError, IOError, OSError, yaml.YAMLError) as err:
        sys.stderr.write('run_offline: %s\n' % err)
        return 2
    if not cfg['world'] and not args.config:
        warn_dropped_markers(args.in_bag, cfg['accepted_ids'])
    t0 = time.time()
    res = run_bag(args.in_bag, args.out_bag, progress=progress_bar('offline run'),
                  seed=cfg['noise_seed'], correction=cfg['correction'], noise=cfg['noise'],
                  calibration_file=cfg['calibration'] or '', ekf_params=cfg['ekf'],
                  accepted_ids=cfg['accepted_ids'], max_range=cfg['max_range'],
                  mount_args=cfg['mount'], smooth=cfg['smooth'],
                  smoother_key_spacing=cfg['key_spacing'], map_period=cfg['map_period'])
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
