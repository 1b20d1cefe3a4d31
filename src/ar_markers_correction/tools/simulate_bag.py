"""Simulate a run of a world (config/worlds/*.yaml) and write it as a bag.

    simulate_bag --world config/worlds/cirs_real.yaml --seed 1 --out run.bag [--laps 1]

The same seed gives the same bag. See ar_markers_correction.tools.sim_bag for the topics.
"""
import argparse

from ar_markers_correction.sim import simulator
from ar_markers_correction.sim.world import load_world
from ar_markers_correction.tools.sim_bag import mount_args, write_bag


def build_parser():
    """The argument parser of ``simulate_bag``."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--world', required=True, help='world YAML (config/worlds/*.yaml)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--laps', type=int, default=1)
    ap.add_argument('--duration', type=float, default=None, help='s (instead of laps)')
    ap.add_argument('--out', required=True, help='bag to write')
    return ap


def main(argv=None):
    """Entry point of scripts/simulate_bag (``argv``: the arguments, default ``sys.argv[1:]``);
    returns the exit status."""
    args = build_parser().parse_args(argv)
    world = load_world(args.world)
    run = simulator.simulate(world, seed=args.seed, laps=None if args.duration else args.laps,
                             duration=args.duration)
    counts = write_bag(run, args.out)
    print('%s: %s, %.1f s; %s' % (args.out, world.name, run.t[-1] - run.t[0],
                                  ', '.join('%s %d' % kv for kv in sorted(counts.items()))))
    print('camera mount args: %s'
          % ' '.join('%s:=%.6f' % kv for kv in sorted(mount_args(run).items())))
    return 0
