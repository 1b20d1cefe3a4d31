"""measure_marker: N readings of one marker at a known position -> a measurement file.

The thesis' measuring script (§13.1, Figure 9.15), with a timeout, a progress bar and a
bag input.  The logic is in :mod:`ar_markers_correction.calibration.measurement`; this module only
feeds it, from the live topic (rospy) or from a bag (rosbag)::

    measure_marker 1-2_2                        # x = 1.2 m, z = 2 m -> ./1-2_2.csv
    measure_marker --x -0.4 --z 1 --out-dir calib/      # -> calib/-0-4_1.csv
    measure_marker 1-2_2 --bag run.bag --id 16 -n 100   # from a recorded bag

Command-line options (``measure_marker --help``)
-----------------------------------------------
NAME : the true position as the thesis names its files, ``<x>_<z>`` with ``-`` for the
    decimal point (``1-2_2``; ``-1-2_2`` for x = -1.2 m), optionally with a directory; the
    file written is ``NAME.csv`` (CSV, header ``xReal,zReal,x_mean,x_stdev,z_mean,z_stdev``).
    Or ``--x X --z Z`` (m) and ``--out-dir``.
--id : int, 16      ArUco id to measure (the thesis used 16).
-n, --count : int, 100      readings to collect (one per image).
--timeout : float, 60       seconds (wall clock) to wait on the live topic before giving up.
--bag FILE : read the detections from a bag instead of the live topic.
--topic : str, /ar_detector/ar_markers      the detector's visualization_msgs/MarkerArray.
--table FILE : also append ``real_x real_z meas_x meas_z`` to this calibration table
    (the layout of thesis Figure 9.17, read by ``fit_calibration --table``).
--force : overwrite an existing measurement file (refused by default, before collecting).
--partial : when the timeout or the end of the bag comes first, write what was collected
    (at least 2 readings) instead of failing.

Subscribers (live mode)
-----------------------
/ar_detector/ar_markers (visualization_msgs/MarkerArray): the detections, camera optical
frame (x right, y down, z forward, m).  ROS remappings (``name:=new``) are accepted.

Exit status: 0 written, 1 not enough readings (timeout / end of the bag), 2 bad arguments.
"""
import argparse
import os
import sys
import threading
import time

from ar_markers_correction.calibration.measurement import (DEFAULT_COUNT, DEFAULT_MARKER_ID,
                                                           MarkerCollector, append_table_row,
                                                           measurement_target)
from ar_markers_correction.tools.replay import progress_bar

DEFAULT_TOPIC = '/ar_detector/ar_markers'
DEFAULT_TIMEOUT = 60.0


def collect_from_bag(collector, path, topic=DEFAULT_TOPIC, progress=None):
    """Feed ``collector`` with the MarkerArrays of ``topic`` in a bag until it is done.

    Parameters
    ----------
    collector : measurement.MarkerCollector
    path : str
        The bag.
    topic : str
    progress : callable(fraction), optional

    Returns
    -------
    int
        MarkerArray messages read.

    Raises
    ------
    ValueError
        If the bag has no messages on ``topic`` (the message lists the topics it has).
    """
    import rosbag
    frames = 0
    with rosbag.Bag(path) as bag:
        topics = bag.get_type_and_topic_info().topics
        if topic not in topics:
            raise ValueError('%s: no topic %s in the bag (it has: %s)'
                             % (path, topic, ', '.join(sorted(topics)) or 'none'))
        for _, msg, _ in bag.read_messages(topics=[topic]):
            frames += 1
            if collector.add_frame(msg.markers) and progress is not None:
                progress(collector.fraction)
            if collector.done:
                break
    return frames


def collect_live(collector, topic=DEFAULT_TOPIC, timeout=DEFAULT_TIMEOUT, progress=None):
    """Feed ``collector`` from the live topic until it is done or ``timeout`` s pass.

    rospy must be initialised (``rospy.init_node``).  The timeout is wall-clock time, so it
    also holds when ``/use_sim_time`` is set and no clock is published.

    Returns
    -------
    int
        MarkerArray messages received.
    """
    import rospy
    from visualization_msgs.msg import MarkerArray
    lock = threading.Lock()
    finished = threading.Event()
    frames = [0]

    def on_markers(msg):
        with lock:
            if finished.is_set():
                return
            frames[0] += 1
            if collector.add_frame(msg.markers) and progress is not None:
                progress(collector.fraction)
            if collector.done:
                finished.set()

    sub = rospy.Subscriber(topic, MarkerArray, on_markers, queue_size=100)
    try:
        deadline = time.time() + timeout
        while not finished.is_set() and not rospy.is_shutdown():
            remaining = deadline - time.time()
            if remaining <= 0:
                break
            finished.wait(min(0.1, remaining))
    finally:
        sub.unregister()
        finished.set()
    with lock:
        return frames[0]


def build_parser():
    ap = argparse.ArgumentParser(
        prog='measure_marker', description=__doc__.split('\n\n')[0],
        epilog='Example: measure_marker 1-2_2 --id 16 -n 100   (the thesis\' Figure 9.15)')
    ap.add_argument('name', nargs='?', help='true position as <x>_<z>, "-" for the decimal '
                    'point, e.g. 1-2_2 (x = 1.2 m, z = 2 m); writes NAME.csv')
    ap.add_argument('--x', type=float, dest='x_real', help='true x of the marker (m, optical '
                    'frame: right of the camera)')
    ap.add_argument('--z', type=float, dest='z_real', help='true z of the marker (m, ahead)')
    ap.add_argument('--out-dir', default=None, help='directory of the file when the position '
                    'is given with --x/--z or NAME has no directory (default: current)')
    ap.add_argument('--id', type=int, default=DEFAULT_MARKER_ID, dest='marker_id',
                    help='ArUco id to measure (default %(default)s)')
    ap.add_argument('-n', '--count', type=int, default=DEFAULT_COUNT,
                    help='readings to collect (default %(default)s)')
    ap.add_argument('--timeout', type=float, default=DEFAULT_TIMEOUT,
                    help='seconds to wait on the live topic (default %(default)s)')
    ap.add_argument('--bag', help='read the detections from this bag instead of the topic')
    ap.add_argument('--topic', default=DEFAULT_TOPIC, help='default %(default)s')
    ap.add_argument('--table', help='also append real_x real_z meas_x meas_z to this table')
    ap.add_argument('--force', action='store_true', help='overwrite an existing file')
    ap.add_argument('--partial', action='store_true',
                    help='write what was collected (>= 2 readings) if the count is not reached')
    ap.add_argument('--quiet', action='store_true', help='no progress bar')
    return ap


def _target(ap, args):
    """``(x_real, z_real, path, collector)`` of the arguments; the output directory is made.

    Bad arguments end the program through ``ap.error`` (exit status 2).
    """
    try:
        x_real, z_real, path = measurement_target(args.name, args.x_real, args.z_real,
                                                  args.out_dir)
        collector = MarkerCollector(args.marker_id, args.count)
    except ValueError as e:
        ap.error(str(e))
    if not args.bag and not args.timeout > 0:
        ap.error('--timeout must be > 0 s, got %g' % args.timeout)
    if os.path.exists(path) and not args.force:
        ap.error('%s exists (use --force to overwrite it)' % path)
    out_dir = os.path.dirname(path)
    if out_dir and not os.path.isdir(out_dir):
        os.makedirs(out_dir)
    return x_real, z_real, path, collector


def _collect(args, collector, progress):
    """Feed ``collector`` from the bag or the live topic; ``(frames read, source name)``."""
    if args.bag:
        return collect_from_bag(collector, args.bag, args.topic, progress), args.bag
    import rospy
    rospy.init_node('measure_marker', anonymous=True)
    source = rospy.resolve_name(args.topic)     # after remapping
    return collect_live(collector, source, args.timeout, progress), source


def _incomplete(args, collector, frames, source):
    """Report a collection that ended before its count; True when nothing is to be written
    (fewer than 2 readings, or no ``--partial``)."""
    why = ('end of the bag' if args.bag else 'timeout after %g s' % args.timeout)
    hint = ''
    if frames == 0:
        hint = (' No MarkerArray arrived on %s: is the detector running (rostopic hz %s)?'
                % (source, source))
    elif collector.n == 0:
        hint = ' Marker %d was never seen: check --id.' % args.marker_id
    if not (args.partial and collector.n >= 2):
        print('measure_marker: %s with %d of %d readings; nothing written.%s'
              % (why, collector.n, args.count, hint), file=sys.stderr)
        return True
    print('measure_marker: %s; --partial: writing %d readings' % (why, collector.n))
    return False


def main(argv=None):
    """Entry point of scripts/measure_marker; returns the exit status."""
    if argv is None:
        argv = sys.argv[1:]
    ap = build_parser()
    args = ap.parse_args([a for a in argv if ':=' not in a])   # ROS remappings: for rospy
    x_real, z_real, path, collector = _target(ap, args)
    print('measure_marker: marker %d at x = %g m, z = %g m: %d readings from %s -> %s'
          % (args.marker_id, x_real, z_real, args.count, args.bag if args.bag else args.topic,
             path))
    progress = None if args.quiet else progress_bar(
        'marker %d (%g, %g)' % (args.marker_id, x_real, z_real), stream=sys.stdout)
    t0 = time.time()
    try:
        frames, source = _collect(args, collector, progress)
    except (ValueError, IOError, OSError) as e:
        sys.stdout.write('\n')
        print('measure_marker: %s' % e, file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        sys.stdout.write('\n')
        print('measure_marker: interrupted; %s' % collector.summary(), file=sys.stderr)
        return 1
    if not collector.done and progress is not None:
        sys.stdout.write('\n')
    print('measure_marker: %d frames in %.1f s; %s' % (frames, time.time() - t0,
                                                       collector.summary()))
    if not collector.done and _incomplete(args, collector, frames, source):
        return 1
    row = collector.write(path, x_real, z_real)
    print('xReal,zReal,x_mean,x_stdev,z_mean,z_stdev')
    print('%g,%g,%.6f,%.6f,%.6f,%.6f' % tuple(row))
    print('measure_marker: wrote %s' % path)
    if args.table:
        append_table_row(args.table, row)
        print('measure_marker: appended to %s' % args.table)
    return 0
