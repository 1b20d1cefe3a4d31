"""Write the Gazebo models of the ArUco tags and a Gazebo world per environment (thesis §13.4).

    generate_aruco_models [--ids 20-29] [--out DIR] [--worlds W.yaml ...] [--worlds-out DIR]

Writes ``<out>/tag_<id>/`` for every id asked for and every marker id of the worlds, and
``<worlds-out>/<world name>.world`` for every world file (default: ``config/worlds/*.yaml``
into ``config/gazebo/``, models into ``build_ws/gazebo_models``).  The files themselves are
:mod:`ar_markers_correction.sim.gazebo_models`'s.  Exit status 0, 1 when a world file is
invalid, 2 on bad arguments.
"""

import argparse
import glob
import os
import sys

from ar_markers_correction import paths
from ar_markers_correction.sim.gazebo_models import (BORDER_PIXELS, BOX_SIZE, DEFAULT_IDS,
                                                     MARKER_PIXELS, black_square_side,
                                                     write_models, write_world)
from ar_markers_correction.sim.world import WorldError, load_world

__all__ = ['parse_ids', 'build_parser', 'main']


def parse_ids(tokens):
    """Ids from ``['20', '21']``, ``['20-29']`` or ``['20,22,24-26']`` (sorted, unique).

    Raises
    ------
    ValueError
        On a token that is not an id or a range ``a-b`` with ``a <= b``, or an id outside
        ``0 .. 1023`` (DICT_ARUCO_ORIGINAL).
    """
    ids = set()
    for tok in tokens:
        for part in str(tok).split(','):
            part = part.strip()
            if not part:
                continue
            try:
                if '-' in part:
                    a, b = (int(v) for v in part.split('-', 1))
                    if b < a:
                        raise ValueError
                    ids.update(range(a, b + 1))
                else:
                    ids.add(int(part))
            except ValueError:
                raise ValueError('marker ids: %r is not an id or a range like 20-29' % part)
    bad = sorted(i for i in ids if not 0 <= i < 1024)
    if bad:
        raise ValueError('marker ids %s: DICT_ARUCO_ORIGINAL has ids 0 .. 1023' % bad)
    return sorted(ids)


def build_parser():
    """The argument parser of ``generate_aruco_models`` (defaults in the source tree)."""
    root = paths.package_root()
    ap = argparse.ArgumentParser(
        prog='generate_aruco_models', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Then: export GAZEBO_MODEL_PATH=<out>:$GAZEBO_MODEL_PATH; gazebo <world>')
    ap.add_argument('--ids', nargs='+', default=['%d-%d' % (DEFAULT_IDS[0], DEFAULT_IDS[-1])],
                    help='marker ids, e.g. 20-29 or 16 17 18 (default %(default)s, the '
                         'thesis\'); the ids of the worlds written are added')
    ap.add_argument('--out', default=os.path.join(root, 'build_ws', 'gazebo_models') if root
                    else 'gazebo_models',
                    help='models directory (default %(default)s; generated, not committed)')
    ap.add_argument('--worlds', nargs='*',
                    default=sorted(glob.glob(os.path.join(root, 'config', 'worlds', '*.yaml')))
                    if root else [],
                    help='world YAML files to convert (default: config/worlds/*.yaml)')
    ap.add_argument('--worlds-out', default=os.path.join(root, 'config', 'gazebo') if root
                    else 'gazebo_worlds',
                    help='directory of the .world files (default %(default)s)')
    ap.add_argument('--no-worlds', action='store_true', help='write the models only')
    ap.add_argument('--marker-px', type=int, default=MARKER_PIXELS,
                    help='marker image side, px (default %(default)s)')
    ap.add_argument('--border-px', type=int, default=BORDER_PIXELS,
                    help='white border, px (default %(default)s)')
    ap.add_argument('--quiet', action='store_true', help='no progress bar')
    return ap


def main(argv=None):
    """Entry point of scripts/generate_aruco_models (``argv``: the arguments, default
    ``sys.argv[1:]``); returns the exit status."""
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        ids = parse_ids(args.ids)
    except ValueError as e:
        ap.error(str(e))
    if args.marker_px < 7 or args.border_px < 0:
        ap.error('--marker-px must be >= 7 (the 7 cells of a DICT_ARUCO_ORIGINAL marker) '
                 'and --border-px >= 0')
    worlds = []
    if not args.no_worlds:
        for path in args.worlds:
            try:
                worlds.append((path, load_world(path)))
            except WorldError as e:
                print('generate_aruco_models: %s' % e, file=sys.stderr)
                return 1
        extra = sorted(set(m.id for _, w in worlds for m in w.markers) - set(ids))
        if extra:
            print('generate_aruco_models: adding the models of the worlds\' ids %s' % extra)
            ids = sorted(set(ids) | set(extra))
    progress = None
    if not args.quiet:
        from ar_markers_correction.tools.replay import progress_bar
        progress = progress_bar('%d tag models' % len(ids), stream=sys.stdout)
    write_models(args.out, ids, args.marker_px, args.border_px, progress)
    print('generate_aruco_models: %d models (ids %s) in %s; black square %.4f m on the %.3f m '
          'face' % (len(ids), ', '.join(map(str, ids)), args.out,
                    black_square_side(BOX_SIZE[0], args.marker_px, args.border_px), BOX_SIZE[0]))
    root = paths.package_root()
    for path, w in worlds:
        out = os.path.join(args.worlds_out, w.name + '.world')
        source = path
        if root and os.path.realpath(path).startswith(root + os.sep):
            source = os.path.relpath(os.path.realpath(path), root)
        write_world(w, out, source)
        print('generate_aruco_models: world %s (%d markers) -> %s' % (w.name, len(w.markers), out))
    if worlds:
        print('Run: GAZEBO_MODEL_PATH=%s:$GAZEBO_MODEL_PATH gazebo %s'
              % (os.path.abspath(args.out), os.path.join(args.worlds_out,
                                                         worlds[0][1].name + '.world')))
    return 0
