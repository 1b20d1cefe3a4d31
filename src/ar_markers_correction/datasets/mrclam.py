"""UTIAS MRCLAM data (one robot) → the TurtleBot pipeline's inputs, ROS-free.

The UTIAS Multi-Robot Cooperative Localization and Mapping Dataset (Leung et al., IJRR 2011)
has, per robot, commanded velocities, range/bearing sightings of barcoded landmarks and Vicon
ground truth (``../shared/data/mrclam/README.md``). This module reads those files and turns
them into what our pipeline consumes; :func:`write_bag` (the only part that needs rosbag,
imported there) writes them as a bag with the topics of :mod:`sim_bag`.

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
* :func:`events` / :func:`run_events`: the conversion (or :func:`bag_events`, a bag read
  back) through :class:`pipeline_runner.PipelineRunner` with :func:`runner_args` of
  ``config/mrclam.yaml`` (:func:`load_config`; :func:`export_config` writes its sections as
  the flat files ``corrector.launch`` takes);
* :func:`sighting_errors` / :func:`fit_sensor_model`: each sighting against the Vicon pose,
  and the deviation model of ``config/mrclam.yaml`` fitted from them;
* :func:`command_pieces` / :func:`preintegrate`: the EKF's motion model and noise between
  two instants, for a batch smoother on the same models (``bench/mrclam_smoother.py``).
"""
import collections
import math
import os

import numpy as np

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
        th = math.atan2(math.sin(th + dth), math.cos(th + dth))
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


# ----------------------------------------------------------------------------------------
# Sensor errors against the truth (for config/mrclam.yaml)
# ----------------------------------------------------------------------------------------

def sighting_errors(conv, time_offset=0.0):
    """Each sighting against the Vicon truth: true and measured optical coordinates.

    Parameters
    ----------
    conv : Conversion
    time_offset : float
        Added to the sighting stamps before the truth is looked up (s).

    Returns
    -------
    dict of ndarray (K,)
        ``id``, ``range``, ``bearing`` (measured), ``range_true``, ``bearing_true``,
        ``x, z`` (measured optical), ``x_true, z_true``; rows without truth are left out.
    """
    s = conv.sightings
    pose = interpolate_truth(conv.truth_t, conv.truth_pose, s.t + time_offset)
    lm = np.array([conv.landmarks[int(i)] for i in s.id]).reshape(-1, 2)
    ok = np.all(np.isfinite(pose), axis=1)
    dx = lm[:, 0] - pose[:, 0]
    dy = lm[:, 1] - pose[:, 1]
    c, sn = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    bx, by = c * dx + sn * dy, -sn * dx + c * dy          # landmark in the robot frame
    r_true = np.hypot(bx, by)
    b_true = np.arctan2(by, bx)
    x, _, z = range_bearing_to_optical(s.range, s.bearing)
    out = {'id': s.id, 'range': s.range, 'bearing': s.bearing, 'range_true': r_true,
           'bearing_true': b_true, 'x': x, 'z': z, 'x_true': -by, 'z_true': bx}
    return dict((k, np.asarray(v)[ok]) for k, v in out.items())


def robust_std(e):
    """1.4826 × the median absolute deviation from the median (a std robust to outliers)."""
    e = np.asarray(e, dtype=float)
    if e.size == 0:
        return float('nan')
    return float(1.4826 * np.median(np.abs(e - np.median(e))))


def binned_robust_std(v, e, edges, min_count=20):
    """Robust std of ``e`` in bins of ``v``: ``(bin centres (median v), std, count)``, bins
    with fewer than ``min_count`` samples left out."""
    v = np.asarray(v, dtype=float)
    e = np.asarray(e, dtype=float)
    centres, stds, counts = [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (v >= a) & (v < b)
        if np.sum(sel) >= min_count:
            centres.append(float(np.median(v[sel])))
            stds.append(robust_std(e[sel]))
            counts.append(int(np.sum(sel)))
    return np.array(centres), np.array(stds), np.array(counts)


# ----------------------------------------------------------------------------------------
# The pipeline on a conversion (no bag) and the configuration
# ----------------------------------------------------------------------------------------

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
        out['t'].append(runner.ekf.t_odom)
        out['pose'].append(p)
        out['cov'].append(c)
        out['odom_t'].append(t)
        out['odom_pose'].append(pose)
    res = dict((k, np.array(v)) for k, v in out.items())
    res['landmarks'] = runner.ekf.landmarks()
    res['counters'] = dict(runner.ekf.counters)
    res['corrector'] = dict(runner.corrector.rejected, accepted=runner.corrector.accepted)
    return res


# ----------------------------------------------------------------------------------------
# The EKF's motion model, for a batch smoother built on the same noise models
# ----------------------------------------------------------------------------------------

def command_pieces(conv, ekf_params):
    """The odometry as the EKF integrates it: pieces ``(a, b, vx, w)`` (arrays (N-1,)).

    With ``ekf_pipeline`` options ``odom_twist_hold: next``, ``odom_delay``,
    ``odom_twist_scale`` and ``max_dt``: command ``k`` (scaled) holds over
    ``[t_k + delay, t_{k+1} + delay]``; a piece longer than ``max_dt`` integrates only
    ``max_dt`` of it, as the EKF does. Duplicate stamps are dropped (the EKF's
    ``odom_stale``).
    """
    from ar_markers_correction.core.pipeline import merge_params
    p = merge_params(ekf_params)
    if p['odom_twist_hold'] != 'next':
        raise ValueError('command_pieces: the MRCLAM model holds each command until the next '
                         "(odom_twist_hold: next), got %r" % (p['odom_twist_hold'],))
    t = np.asarray(conv.odom_t, dtype=float)
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, v, w = t[keep], np.asarray(conv.odom_v)[keep], np.asarray(conv.odom_w)[keep]
    sv, _, sw = [float(s) for s in p['odom_twist_scale']]
    d = float(p['odom_delay'])
    return t[:-1] + d, t[1:] + d, sv * v[:-1], sw * w[:-1]


def preintegrate(pieces, key_times, ekf_params, sample_times=None):
    """Pose increments and covariances between consecutive ``key_times``.

    The equations of :class:`filters.VelocityIntegrator` with ``ekf_pipeline``'s
    ``integrator_noise: velocity`` (``twist_sigma_*``, ``twist_noise_averaging``,
    ``integrator_Q_scale``): per piece of ``dt``, ``P ← A P Aᵀ + B diag(σ²) Bᵀ τ/dt``,
    ``x ← x + B u`` (the heading of the increment at the piece's start), the lateral
    velocity 0 with its σ.

    Parameters
    ----------
    pieces : tuple of arrays
        :func:`command_pieces`.
    key_times : array_like, shape (K,)
        Increasing; the increments are over ``[key_times[i], key_times[i+1]]``.
    ekf_params : dict
        The EKF overrides (``config/mrclam.yaml`` ``ekf``).
    sample_times : array_like, optional
        Increasing stamps at which the increment from the latest key time is recorded too
        (for a dense trajectory).

    Returns
    -------
    inc : ndarray (K-1, 3), cov : ndarray (K-1, 3, 3)
    samples : list of (stamp, key index, increment (3,)) for ``sample_times`` inside
        ``[key_times[0], key_times[-1]]``.
    """
    from ar_markers_correction.core.pipeline import merge_params
    p = merge_params(ekf_params)
    if p['integrator_noise'] != 'velocity':
        raise ValueError("preintegrate: needs integrator_noise: velocity, got %r"
                         % (p['integrator_noise'],))
    lin = np.asarray(p['twist_sigma_linear'], dtype=float)
    const = np.asarray(p['twist_sigma_constant'], dtype=float)
    tau = float(p['twist_noise_averaging']) * float(p['integrator_Q_scale'])
    max_dt = float(p['max_dt'])
    a_all, b_all, v_all, w_all = [np.asarray(x, dtype=float) for x in pieces]
    keys = np.asarray(key_times, dtype=float)
    samples_t = np.asarray(sample_times if sample_times is not None else [], dtype=float)
    n = keys.size
    inc = np.zeros((max(n - 1, 0), 3))
    cov = np.zeros((max(n - 1, 0), 3, 3))
    samples = []
    si = int(np.searchsorted(samples_t, keys[0], side='left')) if n else 0
    pi = max(0, int(np.searchsorted(b_all, keys[0], side='right')) - 1) if n else 0
    for k in range(n - 1):
        t_lo, t_hi = keys[k], keys[k + 1]
        x = np.zeros(3)
        P = np.zeros((3, 3))
        cur = t_lo
        while True:
            # record dense samples up to the current time
            while si < samples_t.size and samples_t[si] <= cur and samples_t[si] <= t_hi:
                if samples_t[si] >= t_lo:
                    samples.append((float(samples_t[si]), k, x.copy()))
                si += 1
            if cur >= t_hi:
                break
            while pi < a_all.size and b_all[pi] <= cur:
                pi += 1
            if pi >= a_all.size or a_all[pi] > cur:
                # no command covers [cur, ...): nothing moves until the next piece or key
                nxt = a_all[pi] if pi < a_all.size else t_hi
                cur = min(max(nxt, cur), t_hi)
                if pi >= a_all.size:
                    cur = t_hi
                continue
            end = min(b_all[pi], t_hi)
            if si < samples_t.size and cur < samples_t[si] < end:
                end = samples_t[si]
            # the EKF integrates at most max_dt of one piece: count what lies inside it
            used = max(0.0, min(end, a_all[pi] + max_dt) - max(cur, a_all[pi]))
            if used > 0.0:
                vx, w = v_all[pi], w_all[pi]
                c, s = math.cos(x[2]), math.sin(x[2])
                A = np.array([[1.0, 0.0, -used * s * vx], [0.0, 1.0, used * c * vx],
                              [0.0, 0.0, 1.0]])
                B = np.array([[c * used, -s * used, 0.0], [s * used, c * used, 0.0],
                              [0.0, 0.0, used]])
                sig = lin * np.abs([vx, vx, w]) + const
                P = A.dot(P).dot(A.T) + B.dot(np.diag(sig ** 2 * tau / used)).dot(B.T)
                x = x + B.dot([vx, 0.0, w])
            cur = end
        inc[k] = x
        cov[k] = 0.5 * (P + P.T)
    return inc, cov, samples


def fit_sensor_model(convs, edges_x=None, edges_z=None, min_count=50):
    """Deviation model of the MRCLAM camera fitted to the sightings against the Vicon truth.

    Per sighting, the error along the line of sight (range − true range) and across it
    (range × wrapped bearing error, ≈ the lateral error). Their robust std
    (:func:`robust_std`) per bin of the measured ``|z'|`` (along) and ``|x'|`` (across) is
    fitted with :func:`calibration.fit_poly2`: ``polyZ_dev`` (σ along the ray, to be read
    with ``measurement_cov_frame: ray``) and ``polyX_dev`` (σ across it).

    Parameters
    ----------
    convs : sequence of Conversion
        The robots pooled.

    Returns
    -------
    dict
        ``polyX_dev``, ``polyZ_dev`` (lists), the bins ``x_bins``, ``z_bins``
        (``(centre, std, count)`` rows), ``n`` sightings used, ``max_range`` (m, the
        largest range).
    """
    from ar_markers_correction.core.calibration import fit_poly2
    from ar_markers_correction.filters.angles import wrap_angle
    errs = [sighting_errors(c) for c in convs]
    e = dict((k, np.concatenate([x[k] for x in errs])) for k in errs[0])
    along = e['range'] - e['range_true']
    across = e['range'] * wrap_angle(e['bearing'] - e['bearing_true'])
    edges_x = np.arange(0.0, 3.01, 0.25) if edges_x is None else edges_x
    edges_z = np.arange(0.0, 9.01, 0.5) if edges_z is None else edges_z
    cx, sx, nx = binned_robust_std(np.abs(e['x']), across, edges_x, min_count)
    cz, sz, nz = binned_robust_std(np.abs(e['z']), along, edges_z, min_count)
    return {'polyX_dev': [float(v) for v in fit_poly2(cx, sx)],
            'polyZ_dev': [float(v) for v in fit_poly2(cz, sz)],
            'x_bins': [list(r) for r in zip(cx.tolist(), sx.tolist(), nx.tolist())],
            'z_bins': [list(r) for r in zip(cz.tolist(), sz.tolist(), nz.tolist())],
            'n': int(along.size), 'max_range': float(np.max(e['range']))}


# ----------------------------------------------------------------------------------------
# The bag (rosbag imported here only)
# ----------------------------------------------------------------------------------------

TOPICS = {'odom': '/odom', 'tf': '/tf', 'markers': '/ar_detector/ar_markers',
          'truth': '/ground_truth/odom', 'truth_map': '/ground_truth/markers'}
#: README noise of the commands (σ = a|u| + b), written as /odom's twist covariance.
README_TWIST_SIGMA = {'v': (0.5, 0.01), 'w': (0.05, 0.04)}


def write_bag(conv, path, progress=None):
    """Write a :class:`Conversion` as a bag with the pipeline's topics (module docstring).

    * ``/odom`` (nav_msgs/Odometry, ``odom`` → ``base_link``, every command): the command as
      the twist (covariance: the README's σv = 0.5|v| + 0.01, σw = 0.05|w| + 0.04), the
      dead-reckoned pose; ``/tf`` ``odom`` → ``base_link`` at the same stamps;
    * ``/ar_detector/ar_markers`` (visualization_msgs/MarkerArray, frame
      :data:`CAMERA_FRAME`): one per sighting stamp, marker id = landmark subject, position
      in the optical frame;
    * ``/ground_truth/odom`` (nav_msgs/Odometry, ``map`` → ``base_link``): Vicon;
    * ``/ground_truth/markers`` (latched, once): the landmark map (``sim_bag`` layout).

    Stamps: :data:`sim_bag.T0` + (t − ``conv.t_start``); LZ4-compressed (a robot is ~100 MB
    uncompressed). Returns the message counts.
    """
    import rosbag
    from visualization_msgs.msg import MarkerArray
    from ar_markers_correction.tools import sim_bag

    def rel(t):
        return float(t) - conv.t_start

    counts = dict((v, 0) for v in TOPICS.values())
    ids = sorted(conv.landmarks)
    xyz = [(conv.landmarks[i][0], conv.landmarks[i][1], 0.0) for i in ids]
    items = []   # (t, order, kind, payload): merged in time order
    for k in range(len(conv.odom_t)):
        items.append((conv.odom_t[k], 0, 'odom', k))
    for k in range(len(conv.truth_t)):
        if conv.odom_t[0] <= conv.truth_t[k] <= conv.odom_t[-1]:
            items.append((conv.truth_t[k], 1, 'truth', k))
    for t, dets in frames(conv.sightings):
        items.append((t, 2, 'markers', dets))
    items.sort(key=lambda it: (it[0], it[1]))
    with rosbag.Bag(path, 'w', compression=rosbag.Compression.LZ4) as bag:
        t0 = rel(conv.odom_t[0])
        gt = sim_bag.truth_markers_msg(t0, ids, xyz)
        bag.write(TOPICS['truth_map'], gt, sim_bag._stamp(t0),
                  connection_header={'latching': '1', 'topic': TOPICS['truth_map'],
                                     'type': 'visualization_msgs/MarkerArray',
                                     'md5sum': MarkerArray._md5sum,
                                     'message_definition': MarkerArray._full_text})
        counts[TOPICS['truth_map']] += 1
        for n, (t, _, kind, payload) in enumerate(items):
            if kind == 'odom':
                k = payload
                m = sim_bag._odom_msg(rel(t), conv.dead_reckoning[k],
                                      (conv.odom_v[k], conv.odom_w[k]))
                m.pose.covariance = [0.0] * 36
                av, bv = README_TWIST_SIGMA['v']
                aw, bw = README_TWIST_SIGMA['w']
                cov = [0.0] * 36
                cov[0] = (av * abs(conv.odom_v[k]) + bv) ** 2
                cov[35] = (aw * abs(conv.odom_w[k]) + bw) ** 2
                m.twist.covariance = cov
                bag.write(TOPICS['odom'], m, m.header.stamp)
                bag.write(TOPICS['tf'], sim_bag._tf_msg(m), m.header.stamp)
                counts[TOPICS['odom']] += 1
                counts[TOPICS['tf']] += 1
            elif kind == 'truth':
                m = sim_bag._odom_msg(rel(t), conv.truth_pose[payload], (0.0, 0.0))
                m.header.frame_id = 'map'
                bag.write(TOPICS['truth'], m, m.header.stamp)
                counts[TOPICS['truth']] += 1
            else:
                m = sim_bag._detections_msg(rel(t), payload, CAMERA_FRAME)
                bag.write(TOPICS['markers'], m, m.markers[0].header.stamp)
                counts[TOPICS['markers']] += 1
            if progress is not None and n % 5000 == 0:
                progress(n / float(len(items)))
    if progress is not None:
        progress(1.0)
    return counts


def bag_events(path):
    """:func:`events` read back from a bag written by :func:`write_bag` (bag stamps, s).

    Returns
    -------
    (list, dict)
        The events, and the truth ``{'t': (M,), 'pose': (M, 3)}`` of ``/ground_truth/odom``
        and ``'landmarks'`` ``{id: (x, y)}`` of ``/ground_truth/markers``.
    """
    import rosbag
    from ar_markers_correction.core.transforms import quaternion_to_yaw
    evs, tt, tp, lms = [], [], [], {}
    with rosbag.Bag(path) as bag:
        for topic, msg, _ in bag.read_messages([TOPICS['odom'], TOPICS['markers'],
                                                TOPICS['truth'], TOPICS['truth_map']]):
            if topic == TOPICS['markers']:
                if msg.markers:
                    evs.append((msg.markers[0].header.stamp.to_sec(), 1, (
                        'frame', msg.markers[0].header.stamp.to_sec(),
                        [(m.id, m.pose.position.x, m.pose.position.y, m.pose.position.z)
                         for m in msg.markers])))
                continue
            if topic == TOPICS['truth_map']:
                for m in msg.markers:
                    if m.ns == 'truth':
                        lms[int(m.id)] = (m.pose.position.x, m.pose.position.y)
                continue
            q = msg.pose.pose.orientation
            pose = (msg.pose.pose.position.x, msg.pose.pose.position.y,
                    quaternion_to_yaw((q.x, q.y, q.z, q.w)))
            t = msg.header.stamp.to_sec()
            if topic == TOPICS['truth']:
                tt.append(t)
                tp.append(pose)
            else:
                evs.append((t, 0, ('odom', t, (msg.twist.twist.linear.x,
                                               msg.twist.twist.angular.z), pose)))
    evs.sort(key=lambda e: (e[0], e[1]))
    return [e[2] for e in evs], {'t': np.array(tt), 'pose': np.array(tp).reshape(-1, 3),
                                 'landmarks': lms}


def bag_epoch():
    """Bag stamp (s) of the time origin ``t_start``: :data:`sim_bag.T0` (kept in sync here
    without importing rospy)."""
    return 1.6e9


def export_config(cfg, out_dir):
    """Write the ``calibration`` and ``ekf`` sections of a :func:`load_config` dict as the flat
    files corrector.launch takes (``calibration_file:=``, ``ekf_params:=``); returns their
    paths."""
    import yaml
    from ar_markers_correction.core.calibration import CalibrationModel
    if not os.path.isdir(out_dir):
        os.makedirs(out_dir)
    cal = os.path.join(out_dir, 'mrclam_calibration.yaml')
    CalibrationModel.from_dict(cfg['calibration']).to_yaml(cal)
    ekf = os.path.join(out_dir, 'mrclam_ekf.yaml')
    with open(ekf, 'w') as f:
        f.write('# turtlebotEKF.py overrides for MRCLAM bags (config/mrclam.yaml, ekf section)\n')
        yaml.safe_dump(dict(cfg['ekf']), f, default_flow_style=None, sort_keys=False)
    return cal, ekf
