"""Convert one robot of the UTIAS MRCLAM dataset to a bag with the pipeline's topics.

    mrclam_to_bag --robot 1 --out robot1.bag [--data .../MRCLAM_Dataset7]
    mrclam_to_bag --fit-sensor-model [--data ...]   # the deviation model of config/mrclam.yaml
    mrclam_to_bag --export-config DIR [--config config/mrclam.yaml]   # flat files for roslaunch

Topics: /odom (the commands as twist, the dead-reckoned pose), /tf, /ar_detector/ar_markers
(camera optical frame, id = landmark subject), /ground_truth/odom (Vicon),
/ground_truth/markers; see ar_markers_correction.datasets.mrclam and
ar_markers_correction.tools.mrclam_bag. Replay through corrector.launch with
noise:=false, the static mount cam_x:=0 cam_y:=0 cam_z:=0 (the default optical rotation
cam_yaw:=-1.5707963 cam_roll:=-1.5707963) and the sensor model and EKF overrides of
config/mrclam.yaml.
"""
import argparse
import json
import sys

from ar_markers_correction.datasets import mrclam
from ar_markers_correction.datasets.mrclam_sensor import fit_sensor_model


def build_parser():
    """The argument parser of ``mrclam_to_bag``."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--data', default=None, help='dataset directory (default: %s)'
                    % ' or '.join(mrclam.DATASET_DIRS))
    ap.add_argument('--robot', type=int, choices=[1, 2, 3, 4, 5])
    ap.add_argument('--out', help='bag to write')
    ap.add_argument('--fit-sensor-model', action='store_true',
                    help='fit the deviation model on robots 1-5 and print it')
    ap.add_argument('--export-config', metavar='DIR',
                    help='write the calibration and ekf sections of --config as flat YAML files '
                         '(corrector.launch calibration_file:= and ekf_params:=)')
    ap.add_argument('--config', default=None, help='default: config/mrclam.yaml of the package')
    return ap


def main(argv=None):
    """Entry point of scripts/mrclam_to_bag (``argv``: the arguments, default
    ``sys.argv[1:]``); returns the exit status."""
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.export_config:
        cfg = mrclam.load_config(args.config or mrclam.default_config_path())
        for path in mrclam.export_config(cfg, args.export_config):
            print(path)
        return 0
    data = args.data or mrclam.find_dataset()
    if data is None:
        ap.error('no MRCLAM dataset found in %s; give --data' % ', '.join(mrclam.DATASET_DIRS))
    if args.fit_sensor_model:
        fit = fit_sensor_model([mrclam.convert(data, r) for r in range(1, 6)])
        print(json.dumps(fit, indent=1))
        return 0
    if args.robot is None or not args.out:
        ap.error('--robot and --out are required (or --fit-sensor-model)')
    try:
        conv = mrclam.convert(data, args.robot)
    except ValueError as err:
        print('mrclam_to_bag: %s' % err, file=sys.stderr)
        return 1
    from ar_markers_correction.tools import mrclam_bag   # rosbag: only to write a bag
    counts = mrclam_bag.write_bag(conv, args.out)
    print('%s: robot %d, %.1f s; %s; dropped sightings: %s; time origin %.0f s -> bag %.0f s'
          % (args.out, args.robot, conv.odom_t[-1] - conv.odom_t[0],
             ', '.join('%s %d' % kv for kv in sorted(counts.items())),
             ', '.join('%s %d' % kv for kv in sorted(conv.dropped.items())), conv.t_start,
             mrclam_bag.bag_epoch()))
    return 0
