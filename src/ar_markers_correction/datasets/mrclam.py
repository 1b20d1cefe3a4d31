"""UTIAS MRCLAM data (one robot) → the TurtleBot pipeline's inputs, ROS-free.

The UTIAS Multi-Robot Cooperative Localization and Mapping Dataset (Leung et al., IJRR 2011)
has, per robot, commanded velocities, range/bearing sightings of barcoded landmarks and Vicon
ground truth (``../shared/data/mrclam/README.md``). This module reads those files and turns
them into what our pipeline consumes; :mod:`ar_markers_correction.tools.mrclam_bag` writes
them as a bag with the topics of :mod:`~ar_markers_correction.tools.sim_bag`.

Files (comment lines start with ``#``, Unix time in seconds)
------------------------------------------------------------
``RobotN_Odometry.dat`` ``t v w``
    COMMANDED forward (m/s) and angular (rad/s) velocity, ~67 Hz.
``RobotN_Measurement.dat`` ``t barcode range bearing``
    The header says "Subject #" but the column is a BARCODE: :func:`read_barcodes` maps it to
    a subject. Bearing counter-clockwise from the heading (rad), range (m).
``RobotN_Groundtruth.dat`` ``t x y theta``
    Vicon, ~100 Hz.
``Barcodes.dat`` ``subject barcode``; subjects 1–5 are the robots, 6–20 the landmarks.
``Landmark_Groundtruth.dat`` ``subject x y sd_x sd_y``.

Decisions of the conversion
---------------------------
* **Marker id = landmark SUBJECT number** (6–20), the numbering of the truth file, so the
  estimated map and ``/ground_truth/markers`` share ids. Sightings of robots (subjects 1–5)
  and of barcodes in no ``Barcodes.dat`` row (34, 43, 50, 52 in Dataset 7) are dropped and
  counted (:class:`Conversion` ``dropped``).
* **Camera.** A camera at the robot's origin looking along its x axis; a sighting
  ``(r, b)`` becomes the optical-frame point (x right, y down, z forward)
  ``x = -r sin b, y = 0, z = r cos b`` (:func:`range_bearing_to_optical`). The mount
  ``base_link → camera_aruco`` is therefore the pure optical rotation at the origin:
  corrector.launch ``cam_x:=0 cam_y:=0 cam_z:=0 cam_yaw:=-1.5707963 cam_pitch:=0
  cam_roll:=-1.5707963`` (:data:`MOUNT_ARGS`); then ``base = (r cos b, r sin b)``.
  All sightings with the same stamp form one frame (one MarkerArray).
* **/odom.** The twist is the command (``linear.x = v``, ``angular.z = w``): the pipeline
  reads the twist, so the commands ARE the noisy odometry (run with ``noise=False``, no
  odomNoise node). The pose is the dead-reckoned integration of the commands
  (:func:`dead_reckon`) from the Vicon pose at the first command, so the EKF (which starts
  at the first odometry pose, ``initial_pose_from_odom``) starts at the truth's start and
  ``/odom``'s pose is the dead-reckoning baseline. The Vicon truth goes on
  ``/ground_truth/odom`` (nav_msgs/Odometry, frame ``map``), never on ``/odom``.
* **Time.** Stamps are shifted to the bag epoch :data:`sim_bag.T0` = 1.6e9 s:
  ``t_bag = T0 + (t - t_start)``, ``t_start`` = the robot's earliest stamp in any of its
  three files, floored to a whole second (:func:`time_origin`); relative times are kept.
  Commands and truth are written from the first command on (the truth before it, the robot
  waiting, is not needed); sightings before the first command are dropped (``before_odom``).

What else is here
-----------------
* :func:`events` / :func:`run_events`: the conversion (or ``tools.mrclam_bag.bag_events``,
  a bag read back) through :class:`pipeline_runner.PipelineRunner` with :func:`runner_args`
  of ``config/mrclam.yaml`` (:func:`load_config`; :func:`export_config` writes its sections
  as the flat files ``corrector.launch`` takes);
* :mod:`~ar_markers_correction.datasets.mrclam_sensor`: each sighting against the Vicon
  pose, and the deviation model of ``config/mrclam.yaml`` fitted from them;
* :mod:`~ar_markers_correction.datasets.mrclam_motion`: the EKF's motion model and noise
  between two instants, for a batch smoother on the same models
  (``bench/mrclam_smoother.py``).
"""
import collections
import math
import os

import numpy as np

from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.paths import SOURCE_ROOT

#: Subjects of the five robots (Barcodes.dat); sightings of them are not landmarks.
ROBOT_SUBJECTS = (1, 2, 3, 4, 5)
#: corrector.launch args of the MRCLAM camera: at the robot's origin, looking along x.
MOUNT_ARGS = {'cam_x': 0.0, 'cam_y': 0.0, 'cam_z': 0.0, 'cam_yaw': -math.pi / 2,
              'cam_pitch': 0.0, 'cam_roll': -math.pi / 2}
CAMERA_FRAME = 'camera_aruco'
DATASET_DIRS = ('/work/shared/data/mrclam',
                os.path.join(SOURCE_ROOT, '..', 'shared', 'data', 'mrclam'))

Sightings = collections.namedtuple('Sightings', ['t', 'id', 'range', 'bearing'])
Conversion = collections.namedtuple('Conversion', [
    'robot', 't_start', 'odom_t', 'odom_v', 'odom_w', 'truth_t', 'truth_pose',
    'sightings', 'landmarks', 'dropped', 'dead_reckoning'])
Conversion.__doc__ = """One robot's data, converted (times in the dataset's clock, s).

``odom_t, odom_v, odom_w`` (N,) the commands; ``truth_t`` (M,), ``truth_pose`` (M, 3) the
Vicon poses from the first command on; ``sightings`` (:class:`Sightings`, landmark subjects
only); ``landmarks`` ``{subject: (x, y)}``; ``dropped`` ``{'robot', 'unknown_barcode', 'no_truth',
'before_odom': int}``; ``dead_reckoning`` (N, 3) the commands integrated from the truth at
``odom_t[0]``; ``t_start`` the time origin (:func:`time_origin`)."""


def find_dataset(dataset='MRCLAM_Dataset7', dirs=DATASET_DIRS):
    """Directory of an MRCLAM dataset, or None when it is nowhere in ``dirs``."""
    for d in dirs:
        p = os.path.normpath(os.path.join(d, dataset))
        if os.path.isfile(os.path.join(p, 'Barcodes.dat')):
            return p
    return None


def read_table(path, columns, max_rows=None):
    """Numeric rows of an MRCLAM ``.dat`` file, comment lines (``#``) and blank lines skipped.

    Parameters
    ----------
    path : str
    columns : int
        Expected number of values per row.
    max_rows : int, optional
        Read only the first ``max_rows`` data rows.

    Returns
    -------
    ndarray, shape (K, columns)

    Raises
    ------
    ValueError
        Naming the file and line of a row with the wrong number of values or a non-number.
    """
    rows = []
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            s = line.strip()
            if not s or s.startswith('#'):
                continue
            parts = s.split()
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                raise ValueError('%s:%d: expected %d numbers, got %r' % (path, lineno, columns, s))
            if len(vals) != columns:
                raise ValueError('%s:%d: expected %d values, got %d (%r)'
                                 % (path, lineno, columns, len(vals), s))
            rows.append(vals)
            if max_rows is not None and len(rows) >= max_rows:
                break
    return np.array(rows, dtype=float).reshape(-1, columns)


def read_barcodes(path):
    """``{barcode: subject}`` from ``Barcodes.dat``."""
    a = read_table(path, 2)
    return dict((int(b), int(s)) for s, b in a)


def read_landmarks(path):
    """``{subject: (x, y)}`` (m) from ``Landmark_Groundtruth.dat`` (the σ columns dropped)."""
    a = read_table(path, 5)
    return collections.OrderedDict((int(r[0]), (float(r[1]), float(r[2]))) for r in a)


def robot_file(data_dir, robot, kind):
    """Path of ``Robot<robot>_<kind>.dat`` (kind: Odometry, Measurement, Groundtruth)."""
    return os.path.join(data_dir, 'Robot%d_%s.dat' % (int(robot), kind))


def barcodes_to_subjects(barcodes, codes, landmark_subjects):
    """Subjects of the barcodes ``codes`` (K,) and why the others are dropped.

    Returns
    -------
    subjects : ndarray of int, shape (K,)
        The subject, or -1 where dropped.
    reason : list of str
        ``''`` (a landmark), ``'robot'`` (subjects 1–5), ``'unknown_barcode'`` (in no
        ``Barcodes.dat`` row) or ``'no_truth'`` (a subject without a landmark truth row).
    """
    landmark_subjects = set(int(s) for s in landmark_subjects)
    subjects = np.full(len(codes), -1, dtype=int)
    reason = []
    for k, c in enumerate(codes):
        s = barcodes.get(int(c))
        if s is None:
            reason.append('unknown_barcode')
        elif s in ROBOT_SUBJECTS:
            reason.append('robot')
        elif s not in landmark_subjects:
            reason.append('no_truth')
        else:
            subjects[k] = s
            reason.append('')
    return subjects, reason


def range_bearing_to_optical(r, b):
    """Range ``r`` (m) and bearing ``b`` (rad, CCW) → camera optical ``(x, y, z)``.

    The camera looks along the robot's x axis (optical z = base x, optical x = -base y):
    ``x = -r sin b``, ``y = 0``, ``z = r cos b``. Arrays broadcast.
    """
    r = np.asarray(r, dtype=float)
    b = np.asarray(b, dtype=float)
    return -r * np.sin(b), np.zeros(np.broadcast(r, b).shape), r * np.cos(b)


def optical_to_range_bearing(x, z):
    """Inverse of :func:`range_bearing_to_optical`: ``(r, b)`` from optical ``x, z``."""
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    return np.hypot(x, z), np.arctan2(-x, z)


def interpolate_truth(truth_t, truth_pose, t):
    """Vicon pose at the stamps ``t`` (linear, yaw on the circle); NaN outside the span."""
    from ar_markers_correction.evaluation.association import interpolate_poses
    out, _ = interpolate_poses(truth_t, truth_pose, np.asarray(t, dtype=float),
                               max_gap=float('inf'))
    return out


def dead_reckon(t, v, w, pose0):
    """Integrate commands held constant over each interval (exact arcs) from ``pose0``.

    Parameters
    ----------
    t, v, w : array_like, shape (N,)
        Stamps (s, increasing), forward (m/s) and angular (rad/s) velocity; command ``k``
        holds over ``[t_k, t_{k+1})``.
    pose0 : (x, y, yaw)
        Pose at ``t[0]``.

    Returns
    -------
    ndarray, shape (N, 3)
        The pose at each stamp.
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    w = np.asarray(w, dtype=float)
    out = np.empty((t.size, 3))
    x, y, th = [float(c) for c in pose0]
    for k in range(t.size):
        out[k] = (x, y, th)
        if k + 1 == t.size:
            break
        dt = t[k + 1] - t[k]
        dth = w[k] * dt
        if abs(dth) < 1e-9:
            x += v[k] * dt * math.cos(th + 0.5 * dth)
            y += v[k] * dt * math.sin(th + 0.5 * dth)
        else:
            rad = v[k] / w[k]
            x += rad * (math.sin(th + dth) - math.sin(th))
            y += rad * (math.cos(th) - math.cos(th + dth))
        th = float(wrap_angle(th + dth))
    return out


def time_origin(*stamp_arrays):
    """The earliest stamp of the arrays, floored to a whole second (s)."""
    firsts = [float(np.min(a)) for a in stamp_arrays if len(a)]
    if not firsts:
        raise ValueError('time_origin: no stamps')
    return math.floor(min(firsts))


def convert(data_dir, robot, max_rows=None):
    """Read and convert one robot's files (see the module docstring).

    Parameters
    ----------
    data_dir : str
        The dataset directory (``.../MRCLAM_Dataset7``).
    robot : int
        1–5.
    max_rows : int or dict, optional
        Read only the first ``max_rows`` rows of each robot file (tests); a dict gives them
        per kind (``{'Odometry': n, 'Measurement': n, 'Groundtruth': n}``).

    Returns
    -------
    Conversion

    Raises
    ------
    ValueError
        A missing file (named), or a robot without commands or truth.
    """
    for kind in ('Odometry', 'Measurement', 'Groundtruth'):
        p = robot_file(data_dir, robot, kind)
        if not os.path.isfile(p):
            raise ValueError('MRCLAM robot %s: no file %s' % (robot, p))
    barcodes = read_barcodes(os.path.join(data_dir, 'Barcodes.dat'))
    landmarks = read_landmarks(os.path.join(data_dir, 'Landmark_Groundtruth.dat'))
    rows = max_rows if isinstance(max_rows, dict) else dict(
        (k, max_rows) for k in ('Odometry', 'Measurement', 'Groundtruth'))
    odom = read_table(robot_file(data_dir, robot, 'Odometry'), 3, rows.get('Odometry'))
    meas = read_table(robot_file(data_dir, robot, 'Measurement'), 4, rows.get('Measurement'))
    truth = read_table(robot_file(data_dir, robot, 'Groundtruth'), 4, rows.get('Groundtruth'))
    if odom.shape[0] < 2 or truth.shape[0] < 2:
        raise ValueError('MRCLAM robot %s: need at least 2 commands and 2 truth poses, got %d '
                         'and %d' % (robot, odom.shape[0], truth.shape[0]))
    odom = odom[np.argsort(odom[:, 0], kind='stable')]
    truth = truth[np.argsort(truth[:, 0], kind='stable')]
    meas = meas[np.argsort(meas[:, 0], kind='stable')]
    t_start = time_origin(odom[:, 0], meas[:, 0], truth[:, 0])
    t0 = odom[0, 0]
    # the truth from the last sample at or before the first command (for interpolation)
    k0 = max(0, int(np.searchsorted(truth[:, 0], t0, side='right')) - 1)
    truth = truth[k0:]
    truth_t, truth_pose = truth[:, 0], truth[:, 1:4].copy()
    subjects, reason = barcodes_to_subjects(barcodes, meas[:, 1], landmarks)
    dropped = dict((r, reason.count(r)) for r in ('robot', 'unknown_barcode', 'no_truth'))
    keep = subjects >= 0
    early = keep & (meas[:, 0] < t0)
    dropped['before_odom'] = int(np.sum(early))
    keep &= ~early
    sightings = Sightings(meas[keep, 0], subjects[keep], meas[keep, 2], meas[keep, 3])
    pose0 = interpolate_truth(truth_t, truth_pose, [t0])[0]
    if not np.all(np.isfinite(pose0)):
        raise ValueError('MRCLAM robot %s: no truth at the first command (t = %.3f)' % (robot, t0))
    dr = dead_reckon(odom[:, 0], odom[:, 1], odom[:, 2], pose0)
    return Conversion(int(robot), t_start, odom[:, 0], odom[:, 1], odom[:, 2], truth_t,
                      truth_pose, sightings, landmarks, dropped, dr)


def frames(sightings):
    """Sightings grouped by stamp: list of ``(t, [(id, x, y, z), ...])`` in the optical frame."""
    x, y, z = range_bearing_to_optical(sightings.range, sightings.bearing)
    out = []
    for k in range(len(sightings.t)):
        det = (int(sightings.id[k]), float(x[k]), float(y[k]), float(z[k]))
        if out and out[-1][0] == sightings.t[k]:
            out[-1][1].append(det)
        else:
            out.append((float(sightings.t[k]), [det]))
    return out


def events(conv):
    """The conversion as pipeline events in stamp order (odometry first at equal stamps).

    ``('odom', t, (v, w), (x, y, yaw))`` with the dead-reckoned pose, ``('frame', t,
    [(id, x, y, z), ...])`` in the camera optical frame; times in the dataset's clock.
    """
    fr = frames(conv.sightings)
    fi = 0
    for k in range(len(conv.odom_t)):
        t = float(conv.odom_t[k])
        while fi < len(fr) and fr[fi][0] < t:
            yield ('frame',) + fr[fi]
            fi += 1
        yield ('odom', t, (float(conv.odom_v[k]), float(conv.odom_w[k])),
               tuple(float(c) for c in conv.dead_reckoning[k]))
    for f in fr[fi:]:
        yield ('frame',) + f


def default_config_path():
    """``config/mrclam.yaml`` of the source tree (or of the installed package via rospkg)."""
    here = os.path.join(SOURCE_ROOT, 'config', 'mrclam.yaml')
    if os.path.isfile(here):
        return os.path.normpath(here)
    import rospkg
    return os.path.join(rospkg.RosPack().get_path('ar_markers_correction'), 'config',
                        'mrclam.yaml')


def load_config(path):
    """``config/mrclam.yaml`` as a dict with the keys ``calibration``, ``accepted_ids``,
    ``max_range``, ``mount``, ``ekf`` (see that file)."""
    import yaml
    with open(path) as f:
        cfg = yaml.safe_load(f) or {}
    missing = [k for k in ('calibration', 'accepted_ids', 'max_range', 'ekf') if k not in cfg]
    if missing:
        raise ValueError('%s: missing section(s) %s' % (path, ', '.join(missing)))
    cfg.setdefault('mount', dict(MOUNT_ARGS))
    return cfg


def runner_args(cfg):
    """:class:`pipeline_runner.PipelineRunner` keyword arguments of a :func:`load_config`
    dict: no odomNoise (the commands are the noisy odometry), the config's sensor model."""
    return {'noise': False, 'correction': True, 'calibration_file': dict(cfg['calibration']),
            'accepted_ids': [int(i) for i in cfg['accepted_ids']],
            'max_range': float(cfg['max_range']), 'mount_args': dict(cfg['mount']),
            'ekf_params': dict(cfg['ekf'])}


def run_events(evs, runner=None, **kwargs):
    """Drive a :class:`pipeline_runner.PipelineRunner` with :func:`events`-style events.

    Returns
    -------
    dict
        ``t`` (the EKF's time of each pose: the odometry stamp + ``odom_delay``), ``pose``
        (K, 3), ``cov`` (K, 3, 3), ``odom_t``, ``odom_pose`` (the input /odom pose at the
        message stamps), ``landmarks``, ``counters``, ``corrector`` (its rejection counts).
    """
    from ar_markers_correction.core.pipeline_runner import PipelineRunner, feed
    runner = runner or PipelineRunner(**kwargs)
    out = {'t': [], 'pose': [], 'cov': [], 'odom_t': [], 'odom_pose': []}
    for t, pose, _ in feed(runner, evs):
        p, c = runner.ekf.pose()
        out['t'].append(runner.ekf.odom_time())
        out['pose'].append(p)
        out['cov'].append(c)
        out['odom_t'].append(t)
        out['odom_pose'].append(pose)
    res = dict((k, np.array(v)) for k, v in out.items())
    res['landmarks'] = runner.ekf.landmarks()
    res['counters'] = dict(runner.ekf.counters())
    res['corrector'] = dict(runner.corrector.rejected, accepted=runner.corrector.accepted)
    return res


def export_config(cfg, out_dir):
    """Write the ``calibration`` and ``ekf`` sections of a :func:`load_config` dict as the flat
    files corrector.launch takes (``calibration_file:=``, ``ekf_params:=``); returns their
    paths."""
    import yaml
    from ar_markers_correction.core.calibration_model import CalibrationModel
    if not os.path.isdir(out_dir):
        os.makedirs(out_dir)
    cal = os.path.join(out_dir, 'mrclam_calibration.yaml')
    CalibrationModel.from_dict(cfg['calibration']).to_yaml(cal)
    ekf = os.path.join(out_dir, 'mrclam_ekf.yaml')
    with open(ekf, 'w') as f:
        f.write('# turtlebotEKF.py overrides for MRCLAM bags (config/mrclam.yaml, ekf section)\n')
        yaml.safe_dump(dict(cfg['ekf']), f, default_flow_style=None, sort_keys=False)
    return cal, ekf
