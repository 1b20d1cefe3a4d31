"""``grade_practice``: grade an EKF-SLAM practice (a ``.py`` file or the notebook) against the
package's filters; see :mod:`ar_markers_correction.evaluation.grader` (ROS-free, as is this
module: it runs on a student's PC with only ``src/`` on the path)."""
import argparse
import os
import sys

from ar_markers_correction.evaluation.grader.load import StudentLoadError, export_notebook
from ar_markers_correction.evaluation.grader.report import (
    CHECK_TIMEOUT, RUN_TIMEOUT, grade_file)
from ar_markers_correction.evaluation.grader.simulated_run import (
    RUN_DURATION, RUN_SEED, RUN_WORLD)


def build_parser():
    ap = argparse.ArgumentParser(
        prog='grade_practice',
        description='Check an EKF-SLAM practice (a .py file or the notebook) against the '
                    'package\'s filters: every method on seeded random inputs, then a whole '
                    'simulated run. Exit status 0 only for full marks.')
    ap.add_argument('file', help='student file: a .py with the classes, or the .ipynb notebook')
    ap.add_argument('--seed', type=int, default=0, help='seed of the random inputs (0)')
    ap.add_argument('--no-run', action='store_true', help='skip the whole-run check')
    ap.add_argument('--world', default=RUN_WORLD, help='world of the run (%s)' % RUN_WORLD)
    ap.add_argument('--run-seed', type=int, default=RUN_SEED,
                    help='seed of the simulated run (%d)' % RUN_SEED)
    ap.add_argument('--duration', type=float, default=RUN_DURATION,
                    help='seconds of the simulated run (%g; 0: one lap)' % RUN_DURATION)
    ap.add_argument('--timeout', type=float, default=CHECK_TIMEOUT,
                    help='time budget of one method check, s (%g)' % CHECK_TIMEOUT)
    ap.add_argument('--run-timeout', type=float, default=RUN_TIMEOUT,
                    help='time budget of the run, s (%g)' % RUN_TIMEOUT)
    ap.add_argument('--export', metavar='OUT.py',
                    help='only write the class cells of the notebook to OUT.py (for '
                         'corrector.launch filter_file:=OUT.py) and exit')
    return ap


def main(argv=None, stream=None):
    """``grade_practice`` command line; returns the exit status."""
    stream = stream or sys.stdout
    args = build_parser().parse_args(argv)
    if args.export:
        if not args.file.endswith('.ipynb'):
            print('grade_practice: --export takes a notebook (.ipynb)', file=sys.stderr)
            return 2
        try:
            n = export_notebook(args.file, args.export)
        except StudentLoadError as e:
            print('grade_practice: %s' % e, file=sys.stderr)
            return 2
        print('%s: %d cells written to %s' % (args.file, n, args.export), file=stream)
        return 0
    if not os.path.isfile(args.file):
        print('grade_practice: no such file: %s' % args.file, file=sys.stderr)
        return 2
    report = grade_file(args.file, stream=stream, seed=args.seed, run=not args.no_run,
                        world=args.world, run_seed=args.run_seed,
                        duration=args.duration or None, timeout=args.timeout,
                        run_timeout=args.run_timeout)
    return 0 if report.full_marks else 1
