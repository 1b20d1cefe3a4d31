"""fit_calibration: the camera calibration from measurements (thesis §9.6.3.1 and §9.7).

The command line of :mod:`ar_markers_correction.calibration.fit_report`: reads a directory of
measurement files or a calibration table, fits the bias surfaces and sigma curves, prints the
report and writes the calibration YAML the corrector loads and a plot.
"""
import argparse
import os
import sys

from ar_markers_correction.calibration.fit_report import (DEVIATION_MODES, fit, format_report,
                                                          load_measurements, plot_fit,
                                                          read_deviation_data)
from ar_markers_correction.core.calibration_model import CalibrationModel


def build_parser():
    """The argument parser of ``fit_calibration``."""
    ap = argparse.ArgumentParser(
        prog='fit_calibration', description=__doc__.split('\n\n')[0],
        epilog='Example (the thesis\' data): fit_calibration --table test/data/fig9_17.tsv '
               '--deviation-data test/data/fig9_22.yaml --out calib.yaml --plot calib.png')
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument('directory', nargs='?', help='directory of measurement files <x>_<z>.csv '
                     '(thesis Figure 9.15, written by measure_marker)')
    src.add_argument('--table', help='calibration table real_x real_z meas_x meas_z '
                     '(thesis Figure 9.17)')
    ap.add_argument('--mirror', action='store_true',
                    help='add the left half of the field of view by negating x (the rows '
                         'must be the right half, x_real >= 0)')
    ap.add_argument('--deviation-data', help='standard-deviation samples (the layout of '
                    'test/data/fig9_22.yaml); default: the stdev columns of the files')
    ap.add_argument('--deviation-fit', choices=DEVIATION_MODES, default='forced',
                    help='forced: free fit, constant set to 0 (the thesis); origin: '
                         'constant fixed at 0; free (default %(default)s)')
    ap.add_argument('--base', help='calibration YAML whose sigma curves (when not fitted), '
                    'sigma_y and sigma_floor are kept (default: the thesis model)')
    ap.add_argument('--reference', help='calibration YAML to compare with (default: the '
                    'thesis model)')
    ap.add_argument('--out', help='write the calibration YAML the corrector loads '
                    '(calibration_file:=...)')
    ap.add_argument('--plot', help='write a PNG of the surfaces and curves with the data')
    return ap


def main(argv=None):
    """Entry point of scripts/fit_calibration (``argv``: the arguments, default
    ``sys.argv[1:]``); returns the exit status."""
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        data = load_measurements(args.directory, args.table, args.mirror)
        deviation = read_deviation_data(args.deviation_data) if args.deviation_data else None
        base = CalibrationModel.from_yaml(args.base) if args.base else None
        reference = CalibrationModel.from_yaml(args.reference) if args.reference else None
        result = fit(data, deviation, args.deviation_fit, base, reference)
    except (ValueError, IOError, OSError) as e:
        print('fit_calibration: %s' % e, file=sys.stderr)
        return 1
    print(format_report(result))
    if args.out:
        result.model.to_yaml(args.out)
        CalibrationModel.from_yaml(args.out)   # what the corrector will do
        print('wrote %s (load it with: roslaunch ar_markers_correction corrector.launch '
              'calibration_file:=%s)' % (args.out, os.path.abspath(args.out)))
    if args.plot:
        plot_fit(result, args.plot)
        print('wrote %s' % args.plot)
    return 0
