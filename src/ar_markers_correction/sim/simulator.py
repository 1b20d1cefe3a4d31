"""ROS-free simulator of a TurtleBot 2 driving a closed route among ArUco markers.

The simulator produces what the robot would have recorded on one of the thesis'
two test environments (``config/worlds/*.yaml``):

* the TRUE trajectory at the odometry rate (stamps, pose ``[x, y, yaw]`` in the
  world frame, twist ``[v, w]`` in the robot frame), from a differential-drive
  pure-pursuit route follower with speed, turn-rate and acceleration limits;
* detection frames at the detection rate: for every frame, the markers inside
  the camera's field of view, range and viewing-angle limits, with their
  position in the camera OPTICAL frame (x right, y down, z forward, metres),
  both TRUE and MEASURED.

The measurement model of the "real" world reproduces the RealSense error the
thesis measured.  The thesis' correction surfaces (SPEC, ``poly23``) map a
MEASURED optical ``(x, z)`` to the TRUE one::

    x_true = poly23(poly_x, x_meas, z_meas)
    z_true = poly23(poly_z, x_meas, z_meas)
    y_true = y_meas

The simulator inverts that map numerically (Newton iterations on the 2x2
system, per detection), so that correcting a simulated noiseless measurement
with the thesis polynomials gives back the truth.  Gaussian noise with the
thesis' standard-deviation model (``poly2``) is then added to the measured
``x, y, z``::

    sigma_x = poly2(sigma_x_poly2, |x|),  sigma_y = sigma_y_m,
    sigma_z = poly2(sigma_z_poly2, |z|),  poly2(p, v) = p0 v^2 + p1 v + p2

evaluated at the TRUE ``|x|, |z|`` and clamped below at ``sigma_floor_m``.
The Gazebo world has neither bias nor noise (as in the thesis).  Optional gross
errors (off by default): outliers (a genuine detection with an extra isotropic
error) and false detections (an id reported where there is no marker), both
flagged in ``SimRun.det_flag``.

Everything here uses numpy and PyYAML only; no rospy.  Randomness comes from
``np.random.default_rng(seed)`` (through a ``SeedSequence``), so the same seed
gives an identical run.

Examples
--------
>>> world = load_world('config/worlds/cirs_real.yaml')      # doctest: +SKIP
>>> run = simulate(world, seed=1)                           # doctest: +SKIP
>>> for stamp, dets in run.frames():                        # doctest: +SKIP
...     for marker_id, x, y, z in dets:
...         pass
"""

import math
import os
from collections import OrderedDict

import numpy as np
import yaml

from ar_markers_correction.core.calibration import (DEFAULT_SIGMA_FLOOR, DEFAULT_SIGMA_Y,
                                                    THESIS_POLY_X, THESIS_POLY_X_DEV,
                                                    THESIS_POLY_Z, THESIS_POLY_Z_DEV,
                                                    CalibrationModel, poly2, poly23)
from ar_markers_correction.core.transforms import rpy_matrix

__all__ = [
    'WorldError', 'Marker', 'RobotModel', 'CameraModel', 'NoiseModel', 'World',
    'load_world', 'world_from_dict',
    'poly23', 'poly23_gradient', 'poly2', 'invert_correction', 'apply_correction',
    'sigma_model', 'camera_mount_matrix', 'camera_position', 'optical_positions', 'visibility',
    'follow_route', 'simulate', 'SimRun',
    'FLAG_TRUE', 'FLAG_OUTLIER', 'FLAG_FALSE',
]

#: ``SimRun.det_flag`` value of a genuine detection.
FLAG_TRUE = 0
#: ``SimRun.det_flag`` value of a genuine detection whose measurement is an outlier.
FLAG_OUTLIER = 1
#: ``SimRun.det_flag`` value of a false detection (no marker there).
FLAG_FALSE = 2

#: Rotation from the camera body frame (x forward, y left, z up; REP-103) to the
#: optical frame (x right, y down, z forward): columns are the optical axes
#: expressed in the body frame.
_BODY_R_OPTICAL = np.array([[0.0, 0.0, 1.0],
                            [-1.0, 0.0, 0.0],
                            [0.0, -1.0, 0.0]])


class WorldError(ValueError):
    """A world description (YAML file or dict) is missing a key or has a bad value."""


# ----------------------------------------------------------------------------------------
# World description
# ----------------------------------------------------------------------------------------

class Marker(object):
    """One ArUco marker of the world.

    Parameters
    ----------
    id : int
        ArUco id.
    x, y, z : float
        Centre of the marker in the world frame, metres (z is the height above the floor).
    facing : float
        Yaw of the marker's face normal in the world frame, radians: the direction the
        printed side looks at (into the arena).
    wall : str
        Where it hangs ("south", "east", "north", "west" or "interior"); documentation only.
    """

    def __init__(self, id, x, y, z, facing, wall='interior'):
        self.id = int(id)
        self.x = float(x)
        self.y = float(y)
        self.z = float(z)
        self.facing = float(facing)
        self.wall = str(wall)

    @property
    def position(self):
        """ndarray, shape (3,): ``[x, y, z]`` in the world frame (m)."""
        return np.array([self.x, self.y, self.z])

    @property
    def normal(self):
        """ndarray, shape (3,): unit normal of the printed face in the world frame."""
        return np.array([math.cos(self.facing), math.sin(self.facing), 0.0])

    def __repr__(self):
        return 'Marker(id=%d, x=%.3f, y=%.3f, z=%.3f, facing=%.1f deg, wall=%s)' % (
            self.id, self.x, self.y, self.z, math.degrees(self.facing), self.wall)


class RobotModel(object):
    """Route-follower limits of the differential-drive base.

    Parameters
    ----------
    speed : float
        Cruise linear speed, m/s.
    max_angular : float
        Turn-rate limit, rad/s.
    max_accel : float
        Linear acceleration limit, m/s^2 (also used to brake to a stop at the end).
    max_angular_accel : float
        Angular acceleration limit, rad/s^2.
    lookahead : float
        Pure-pursuit lookahead distance along the route, m.
    """

    def __init__(self, speed=0.2, max_angular=0.5, max_accel=0.3, max_angular_accel=1.5,
                 lookahead=0.3):
        self.speed = float(speed)
        self.max_angular = float(max_angular)
        self.max_accel = float(max_accel)
        self.max_angular_accel = float(max_angular_accel)
        self.lookahead = float(lookahead)


class CameraModel(object):
    """Camera mount and detection limits.

    Parameters
    ----------
    mount_xyz : sequence of 3 float
        Position of the camera in ``base_link``, m.
    mount_rpy : sequence of 3 float
        Roll, pitch, yaw of the camera BODY frame (x forward, y left, z up) in
        ``base_link``, radians.  The optical frame (x right, y down, z forward) is
        the body frame turned by the usual REP-103 optical rotation.
    fov_horizontal : float
        Total horizontal field of view, radians (a marker is seen when
        ``|atan2(x, z)| <= fov_horizontal / 2`` in the optical frame).
    fov_vertical : float
        Total vertical field of view, radians (``|atan2(y, z)| <= fov_vertical / 2``).
    min_range, max_range : float
        Limits on the Euclidean distance from the camera to the marker centre, m.
    max_viewing_angle : float
        Largest angle between the marker's face normal and the line from the marker to
        the camera, radians (a marker seen from behind, angle > 90 deg, never counts).
    frame_id : str
        Name of the optical frame (for the ROS wrappers).
    """

    def __init__(self, mount_xyz=(0.10, 0.0, 0.20), mount_rpy=(0.0, 0.0, 0.0),
                 fov_horizontal=math.radians(62.0), fov_vertical=math.radians(42.5),
                 min_range=0.15, max_range=4.5, max_viewing_angle=math.radians(60.0),
                 frame_id='camera_color_optical_frame'):
        self.mount_xyz = np.asarray(mount_xyz, dtype=float).reshape(3)
        self.mount_rpy = np.asarray(mount_rpy, dtype=float).reshape(3)
        self.fov_horizontal = float(fov_horizontal)
        self.fov_vertical = float(fov_vertical)
        self.min_range = float(min_range)
        self.max_range = float(max_range)
        self.max_viewing_angle = float(max_viewing_angle)
        self.frame_id = str(frame_id)


class NoiseModel(object):
    """Camera measurement error: systematic bias, Gaussian noise, outliers, false detections.

    Parameters
    ----------
    bias : bool
        Simulate the thesis' systematic error (inverse of its correction surfaces).
    poly_x, poly_z : sequence of 9 float
        The correction surfaces (``poly23`` coefficients, SPEC order), measured -> true;
        the thesis' by default.
    noise : bool
        Add Gaussian noise.
    sigma_x_poly2, sigma_z_poly2 : sequence of 3 float
        ``poly2`` coefficients of the standard deviation of x and z (m) against |x|, |z|.
    sigma_y : float
        Standard deviation of y, m.
    sigma_floor : float
        Lower clamp of every standard deviation, m.
    outlier_probability : float
        Probability that a genuine detection gets an extra isotropic error.
    outlier_sigma : float
        Standard deviation of that extra error, m.
    false_rate : float
        Probability per frame of one false detection.
    false_ids : sequence of int
        Ids a false detection takes (drawn uniformly).
    """

    def __init__(self, bias=False, poly_x=THESIS_POLY_X, poly_z=THESIS_POLY_Z, noise=False,
                 sigma_x_poly2=THESIS_POLY_X_DEV, sigma_z_poly2=THESIS_POLY_Z_DEV,
                 sigma_y=DEFAULT_SIGMA_Y, sigma_floor=DEFAULT_SIGMA_FLOOR,
                 outlier_probability=0.0, outlier_sigma=0.3, false_rate=0.0, false_ids=(30,)):
        self.bias = bool(bias)
        self.poly_x = np.asarray(poly_x, dtype=float)
        self.poly_z = np.asarray(poly_z, dtype=float)
        self.noise = bool(noise)
        self.sigma_x_poly2 = np.asarray(sigma_x_poly2, dtype=float)
        self.sigma_z_poly2 = np.asarray(sigma_z_poly2, dtype=float)
        self.sigma_y = float(sigma_y)
        self.sigma_floor = float(sigma_floor)
        self.outlier_probability = float(outlier_probability)
        self.outlier_sigma = float(outlier_sigma)
        self.false_rate = float(false_rate)
        self.false_ids = [int(i) for i in false_ids]


class World(object):
    """A test environment: markers, closed route, robot, camera, noise and rates.

    Attributes
    ----------
    name : str
    description : str
    frame_id : str
        World frame name.
    arena : dict
        ``x_min, x_max, y_min, y_max`` of the arena, m.
    markers : list of Marker
    accepted_ids : list of int
        Ids the corrector configured for this world must accept.
    waypoints : ndarray, shape (K, 2)
        The closed route (the last point joins back to the first), m.
    robot : RobotModel
    camera : CameraModel
    noise : NoiseModel
    odom_rate, detection_rate : float
        Hz.
    source : str
        Where the description came from (a path or ``'<dict>'``).
    """

    def __init__(self, name, markers, waypoints, robot, camera, noise, odom_rate=50.0,
                 detection_rate=15.0, accepted_ids=None, arena=None, frame_id='map',
                 description='', source='<dict>'):
        self.name = name
        self.description = description
        self.frame_id = frame_id
        self.arena = arena or {}
        self.markers = list(markers)
        self.accepted_ids = (sorted(m.id for m in self.markers) if accepted_ids is None
                             else [int(i) for i in accepted_ids])
        self.waypoints = np.asarray(waypoints, dtype=float)
        self.robot = robot
        self.camera = camera
        self.noise = noise
        self.odom_rate = float(odom_rate)
        self.detection_rate = float(detection_rate)
        self.source = source

    @property
    def marker_ids(self):
        """ndarray of int, shape (M,): the marker ids in file order."""
        return np.array([m.id for m in self.markers], dtype=int)

    @property
    def marker_positions(self):
        """ndarray, shape (M, 3): marker centres in the world frame (m)."""
        return np.array([m.position for m in self.markers]).reshape(-1, 3)

    @property
    def marker_normals(self):
        """ndarray, shape (M, 3): unit face normals in the world frame."""
        return np.array([m.normal for m in self.markers]).reshape(-1, 3)

    def marker(self, marker_id):
        """Return the :class:`Marker` with id ``marker_id`` (KeyError if absent)."""
        for m in self.markers:
            if m.id == int(marker_id):
                return m
        raise KeyError('world %r has no marker with id %r' % (self.name, marker_id))

    def route_length(self):
        """Length of the closed polyline through the waypoints, m."""
        closed = np.vstack([self.waypoints, self.waypoints[:1]])
        return float(np.sum(np.hypot(*np.diff(closed, axis=0).T)))

    def __repr__(self):
        return 'World(%r, %d markers, route %.2f m, source=%r)' % (
            self.name, len(self.markers), self.route_length(), self.source)


def _get(d, key, where, kind=None, default=KeyError):
    """Fetch ``d[key]`` with a clear error naming the input and what was expected."""
    if not isinstance(d, dict):
        raise WorldError('%s: expected a mapping, got %r' % (where, type(d).__name__))
    if key not in d:
        if default is KeyError:
            raise WorldError('%s: missing key %r' % (where, key))
        return default
    value = d[key]
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise WorldError('%s.%s: expected a number, got %r' % (where, key, value))
        if not math.isfinite(value):
            raise WorldError('%s.%s: expected a finite number, got %r' % (where, key, value))
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise WorldError('%s.%s: expected an integer, got %r' % (where, key, value))
        return int(value)
    if kind is bool:
        if not isinstance(value, bool):
            raise WorldError('%s.%s: expected true or false, got %r' % (where, key, value))
        return value
    return value


def _positive(value, where):
    if not value > 0.0:
        raise WorldError('%s: expected a positive value, got %r' % (where, value))
    return value


def _number_list(value, where, length=None):
    if (not isinstance(value, (list, tuple)) or
            any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
        raise WorldError('%s: expected a list of numbers, got %r' % (where, value))
    if length is not None and len(value) != length:
        raise WorldError('%s: expected %d numbers, got %d' % (where, length, len(value)))
    return [float(v) for v in value]


def world_from_dict(d, source='<dict>', base_dir=None):
    """Build and validate a :class:`World` from the mapping of a world YAML file.

    Parameters
    ----------
    d : dict
        The parsed YAML (see ``config/worlds/cirs_real.yaml`` for the keys).
    source : str
        Name used in error messages.
    base_dir : str or None
        Directory that a relative ``noise.bias.calibration_file`` is resolved against
        (the world file's directory; ``None``: the current directory).

    Returns
    -------
    World

    Raises
    ------
    WorldError
        On a missing key, a value of the wrong type or out of range, duplicate marker
        ids, or a route with fewer than 3 waypoints or a zero-length segment.
    """
    w = source
    if not isinstance(d, dict):
        raise WorldError('%s: expected a mapping at the top level, got %r' % (w, type(d).__name__))
    name = str(_get(d, 'name', w))

    raw_markers = _get(d, 'markers', w)
    if not isinstance(raw_markers, list) or not raw_markers:
        raise WorldError('%s.markers: expected a non-empty list' % w)
    markers = []
    for i, m in enumerate(raw_markers):
        where = '%s.markers[%d]' % (w, i)
        markers.append(Marker(
            _get(m, 'id', where, int), _get(m, 'x', where, float), _get(m, 'y', where, float),
            _get(m, 'z', where, float), math.radians(_get(m, 'facing_deg', where, float)),
            _get(m, 'wall', where, None, 'interior')))
    ids = [m.id for m in markers]
    if len(set(ids)) != len(ids):
        raise WorldError('%s.markers: duplicate marker ids in %r' % (w, ids))

    accepted = _get(d, 'accepted_ids', w, None, None)
    if accepted is not None:
        if (not isinstance(accepted, list) or
                any(isinstance(i, bool) or not isinstance(i, int) for i in accepted)):
            raise WorldError('%s.accepted_ids: expected a list of integers, got %r' % (w, accepted))
        missing = sorted(set(ids) - set(accepted))
        if missing:
            raise WorldError('%s.accepted_ids: does not cover marker ids %r' % (w, missing))

    route = _get(d, 'route', w)
    raw_wp = _get(route, 'waypoints', w + '.route')
    if not isinstance(raw_wp, list) or len(raw_wp) < 3:
        raise WorldError('%s.route.waypoints: expected a list of at least 3 [x, y] points' % w)
    waypoints = np.array([_number_list(p, '%s.route.waypoints[%d]' % (w, i), 2)
                          for i, p in enumerate(raw_wp)])
    if np.allclose(waypoints[0], waypoints[-1]):
        waypoints = waypoints[:-1]          # the route is closed anyway
    seg = np.hypot(*np.diff(np.vstack([waypoints, waypoints[:1]]), axis=0).T)
    if np.any(seg < 1e-6):
        raise WorldError('%s.route.waypoints: segment %d has zero length'
                         % (w, int(np.argmin(seg))))
    if len(waypoints) < 3:
        raise WorldError('%s.route.waypoints: expected at least 3 distinct points' % w)

    r = _get(d, 'robot', w)
    wr = w + '.robot'
    robot = RobotModel(
        speed=_positive(_get(r, 'speed_mps', wr, float), wr + '.speed_mps'),
        max_angular=_positive(_get(r, 'max_angular_rad_s', wr, float), wr + '.max_angular_rad_s'),
        max_accel=_positive(_get(r, 'max_accel_mps2', wr, float), wr + '.max_accel_mps2'),
        max_angular_accel=_positive(_get(r, 'max_angular_accel_rad_s2', wr, float),
                                    wr + '.max_angular_accel_rad_s2'),
        lookahead=_positive(_get(r, 'lookahead_m', wr, float), wr + '.lookahead_m'))

    c = _get(d, 'camera', w)
    wc = w + '.camera'
    mount = _get(c, 'mount', wc)
    wm = wc + '.mount'
    fov_h = _get(c, 'fov_horizontal_deg', wc, float)
    fov_v = _get(c, 'fov_vertical_deg', wc, float)
    for key, val in (('fov_horizontal_deg', fov_h), ('fov_vertical_deg', fov_v)):
        if not 0.0 < val < 180.0:
            raise WorldError('%s.%s: expected a value in (0, 180), got %r' % (wc, key, val))
    view = _get(c, 'max_viewing_angle_deg', wc, float)
    if not 0.0 < view <= 90.0:
        raise WorldError('%s.max_viewing_angle_deg: expected a value in (0, 90], got %r'
                         % (wc, view))
    min_range = _get(c, 'min_range_m', wc, float, 0.0)
    max_range = _positive(_get(c, 'max_range_m', wc, float), wc + '.max_range_m')
    if not 0.0 <= min_range < max_range:
        raise WorldError('%s: expected 0 <= min_range_m < max_range_m, got %r and %r'
                         % (wc, min_range, max_range))
    camera = CameraModel(
        mount_xyz=[_get(mount, k, wm, float) for k in ('x_m', 'y_m', 'z_m')],
        mount_rpy=[math.radians(_get(mount, k, wm, float, 0.0))
                   for k in ('roll_deg', 'pitch_deg', 'yaw_deg')],
        fov_horizontal=math.radians(fov_h), fov_vertical=math.radians(fov_v),
        min_range=min_range, max_range=max_range, max_viewing_angle=math.radians(view),
        frame_id=str(_get(c, 'frame_id', wc, None, 'camera_color_optical_frame')))

    n = _get(d, 'noise', w)
    wn = w + '.noise'
    b = _get(n, 'bias', wn)
    wb = wn + '.bias'
    bias_on = _get(b, 'enabled', wb, bool)
    poly_x, poly_z = list(THESIS_POLY_X), list(THESIS_POLY_Z)
    cal_file = _get(b, 'calibration_file', wb, None, None)
    if cal_file is not None:
        cal_path = str(cal_file)
        if not os.path.isabs(cal_path) and base_dir is not None:
            cal_path = os.path.join(base_dir, cal_path)
        try:
            cal = CalibrationModel.from_yaml(cal_path, ignore_unknown=True)
        except (IOError, OSError, ValueError) as e:
            raise WorldError('%s.calibration_file: cannot load %r (%s)' % (wb, cal_path, e))
        poly_x, poly_z = list(cal.polyX), list(cal.polyZ)
    if 'poly_x' in b or 'poly_z' in b:
        if cal_file is not None:
            raise WorldError('%s: give either calibration_file or poly_x / poly_z, not both' % wb)
        poly_x = _number_list(_get(b, 'poly_x', wb), wb + '.poly_x', 9)
        poly_z = _number_list(_get(b, 'poly_z', wb), wb + '.poly_z', 9)
    false_ids = _get(n, 'false_detection_ids', wn, None, [30])
    if (not isinstance(false_ids, list) or not false_ids or
            any(isinstance(i, bool) or not isinstance(i, int) for i in false_ids)):
        raise WorldError('%s.false_detection_ids: expected a non-empty list of integers, got %r'
                         % (wn, false_ids))
    probs = {}
    for key in ('outlier_probability', 'false_detection_rate_per_frame'):
        probs[key] = _get(n, key, wn, float, 0.0)
        if not 0.0 <= probs[key] <= 1.0:
            raise WorldError('%s.%s: expected a probability in [0, 1], got %r'
                             % (wn, key, probs[key]))
    noise = NoiseModel(
        bias=bias_on, poly_x=poly_x, poly_z=poly_z,
        noise=_get(n, 'enabled', wn, bool),
        sigma_x_poly2=_number_list(_get(n, 'sigma_x_poly2', wn), wn + '.sigma_x_poly2', 3),
        sigma_z_poly2=_number_list(_get(n, 'sigma_z_poly2', wn), wn + '.sigma_z_poly2', 3),
        sigma_y=_get(n, 'sigma_y_m', wn, float),
        sigma_floor=_get(n, 'sigma_floor_m', wn, float, DEFAULT_SIGMA_FLOOR),
        outlier_probability=probs['outlier_probability'],
        outlier_sigma=_get(n, 'outlier_sigma_m', wn, float, 0.3),
        false_rate=probs['false_detection_rate_per_frame'],
        false_ids=false_ids)

    rates = _get(d, 'rates', w)
    odom_rate = _positive(_get(rates, 'odom_hz', w + '.rates', float), w + '.rates.odom_hz')
    det_rate = _positive(_get(rates, 'detection_hz', w + '.rates', float),
                         w + '.rates.detection_hz')

    arena = _get(d, 'arena', w, None, {})
    if not isinstance(arena, dict):
        raise WorldError('%s.arena: expected a mapping' % w)

    return World(name, markers, waypoints, robot, camera, noise, odom_rate, det_rate,
                 accepted_ids=accepted, arena=dict(arena),
                 frame_id=str(_get(d, 'frame_id', w, None, 'map')),
                 description=str(_get(d, 'description', w, None, '')), source=source)


def load_world(path):
    """Load and validate a world YAML file.

    Parameters
    ----------
    path : str
        Path of the file, e.g. ``config/worlds/cirs_real.yaml``.

    Returns
    -------
    World

    Raises
    ------
    WorldError
        If the file cannot be read or parsed, or fails validation (the message names
        the file and the key).
    """
    try:
        with open(path, 'r') as f:
            d = yaml.safe_load(f)
    except (IOError, OSError) as e:
        raise WorldError('%s: cannot read the world file (%s)' % (path, e))
    except yaml.YAMLError as e:
        raise WorldError('%s: not valid YAML (%s)' % (path, e))
    return world_from_dict(d, source=str(path), base_dir=os.path.dirname(os.path.abspath(path)))


# ----------------------------------------------------------------------------------------
# Measurement model: bias (inverse of the thesis' correction) and noise
# ----------------------------------------------------------------------------------------

def poly23_gradient(p, x, y):
    """Partial derivatives of ``poly23(p, x, y)``.

    ``d/dx = p1 + 2 p3 x + p4 y + 2 p6 x y + p7 y^2``,
    ``d/dy = p2 + p4 x + 2 p5 y + p6 x^2 + 2 p7 x y + 3 p8 y^2``.

    Parameters
    ----------
    p : array_like, shape (9,)
    x, y : float or ndarray

    Returns
    -------
    (dfdx, dfdy) : tuple of float or ndarray, shaped like ``x``.
    """
    p = np.asarray(p, dtype=float)
    dfdx = p[1] + 2.0 * p[3] * x + p[4] * y + 2.0 * p[6] * x * y + p[7] * y * y
    dfdy = (p[2] + p[4] * x + 2.0 * p[5] * y + p[6] * x * x + 2.0 * p[7] * x * y
            + 3.0 * p[8] * y * y)
    return dfdx, dfdy


def apply_correction(poly_x, poly_z, x, z):
    """The thesis' correction: measured optical ``(x, z)`` -> true ``(x, z)``.

    Parameters
    ----------
    poly_x, poly_z : array_like, shape (9,)
    x, z : float or ndarray

    Returns
    -------
    (x_true, z_true)
    """
    return poly23(poly_x, x, z), poly23(poly_z, x, z)


def invert_correction(poly_x, poly_z, x_true, z_true, tol=1e-12, max_iter=50):
    """Measured ``(x, z)`` whose thesis correction is ``(x_true, z_true)``.

    Solves ``poly23(poly_x, x, z) = x_true, poly23(poly_z, x, z) = z_true`` by Newton
    iterations on the 2x2 system, element by element, starting from the truth.

    Parameters
    ----------
    poly_x, poly_z : array_like, shape (9,)
        Correction surfaces, measured -> true (SPEC order).
    x_true, z_true : float or ndarray
        True optical coordinates, m.
    tol : float
        Stop when every residual is below ``tol`` (m).
    max_iter : int

    Returns
    -------
    (x_meas, z_meas) : ndarray, shaped like the broadcast inputs.

    Raises
    ------
    ArithmeticError
        If the iteration does not converge (outside the region where the surfaces are
        invertible).
    """
    xt = np.asarray(x_true, dtype=float)
    zt = np.asarray(z_true, dtype=float)
    xt, zt = np.broadcast_arrays(xt, zt)
    x = xt.copy()
    z = zt.copy()
    for _ in range(max_iter):
        fx = poly23(poly_x, x, z) - xt
        fz = poly23(poly_z, x, z) - zt
        if x.size == 0 or max(np.max(np.abs(fx)), np.max(np.abs(fz))) < tol:
            return x, z
        a, b = poly23_gradient(poly_x, x, z)
        c, d = poly23_gradient(poly_z, x, z)
        det = a * d - b * c
        x = x - (d * fx - b * fz) / det
        z = z - (a * fz - c * fx) / det
    fx = poly23(poly_x, x, z) - xt
    fz = poly23(poly_z, x, z) - zt
    worst = max(np.max(np.abs(fx)), np.max(np.abs(fz)))
    if not worst < max(tol, 1e-10):
        raise ArithmeticError('invert_correction: no convergence after %d iterations '
                              '(residual %.3g m)' % (max_iter, worst))
    return x, z


def sigma_model(noise, xyz):
    """Standard deviation of the measured optical coordinates (thesis' poly2 model).

    Parameters
    ----------
    noise : NoiseModel
    xyz : ndarray, shape (N, 3)
        Optical positions where the model is evaluated (the true ones), m.

    Returns
    -------
    ndarray, shape (N, 3)
        ``[sigma_x, sigma_y, sigma_z]`` per row, each clamped at ``noise.sigma_floor``.
    """
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    sx = poly2(noise.sigma_x_poly2, np.abs(xyz[:, 0]))
    sz = poly2(noise.sigma_z_poly2, np.abs(xyz[:, 2]))
    sy = np.full(len(xyz), noise.sigma_y)
    return np.maximum(np.column_stack([sx, sy, sz]), noise.sigma_floor)


# ----------------------------------------------------------------------------------------
# Geometry: camera mount, optical positions, visibility
# ----------------------------------------------------------------------------------------

def camera_mount_matrix(camera):
    """Homogeneous transform ``base_link <- camera optical frame``.

    Parameters
    ----------
    camera : CameraModel

    Returns
    -------
    ndarray, shape (4, 4)
        ``T`` with ``p_base = T[:3, :3] @ p_optical + T[:3, 3]``.
    """
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*camera.mount_rpy).dot(_BODY_R_OPTICAL)
    T[:3, 3] = camera.mount_xyz
    return T


def optical_positions(pose, camera, points):
    """Positions of world points in the camera optical frame.

    Parameters
    ----------
    pose : array_like, shape (3,)
        Robot pose ``[x, y, yaw]`` in the world frame (``base_link`` is on the floor).
    camera : CameraModel
    points : ndarray, shape (M, 3)
        World points, m.

    Returns
    -------
    ndarray, shape (M, 3)
        ``[x right, y down, z forward]``, m.
    """
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(points, dtype=float).reshape(-1, 3) - np.array([x, y, 0.0])
    base = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
    T = camera_mount_matrix(camera)
    return (base - T[:3, 3]).dot(T[:3, :3])         # R^T (p - t), row-wise


def camera_position(pose, camera):
    """Camera centre in the world frame for robot pose ``[x, y, yaw]``; shape (3,)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    t = camera.mount_xyz
    return np.array([pose[0] + c * t[0] - s * t[1], pose[1] + s * t[0] + c * t[1], t[2]])


def visibility(pose, camera, positions, normals):
    """Which markers the camera sees from a robot pose, and where.

    A marker is seen when all hold (optical frame ``p = [x, y, z]``):
    ``z > 0``; ``|atan2(x, z)| <= fov_horizontal / 2``; ``|atan2(y, z)| <= fov_vertical / 2``;
    ``min_range <= |p| <= max_range``; and the angle between the marker's face normal and
    the line from the marker to the camera is at most ``max_viewing_angle``.
    Occlusion is not modelled.

    Parameters
    ----------
    pose : array_like, shape (3,)
        ``[x, y, yaw]`` of the robot in the world frame.
    camera : CameraModel
    positions : ndarray, shape (M, 3)
        Marker centres in the world frame.
    normals : ndarray, shape (M, 3)
        Unit face normals in the world frame.

    Returns
    -------
    seen : ndarray of bool, shape (M,)
    optical : ndarray, shape (M, 3)
        Optical-frame positions of all markers (seen or not).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    normals = np.asarray(normals, dtype=float).reshape(-1, 3)
    p = optical_positions(pose, camera, positions)
    rng = np.sqrt(np.sum(p * p, axis=1))
    to_cam = camera_position(pose, camera) - positions
    dist = np.sqrt(np.sum(to_cam * to_cam, axis=1))
    cos_view = np.sum(to_cam * normals, axis=1) / np.maximum(dist, 1e-12)
    eps = 1e-12
    seen = ((p[:, 2] > 0.0)
            & (np.abs(np.arctan2(p[:, 0], p[:, 2])) <= 0.5 * camera.fov_horizontal + eps)
            & (np.abs(np.arctan2(p[:, 1], p[:, 2])) <= 0.5 * camera.fov_vertical + eps)
            & (rng >= camera.min_range) & (rng <= camera.max_range + eps)
            & (cos_view >= math.cos(camera.max_viewing_angle) - eps))
    return seen, p


# ----------------------------------------------------------------------------------------
# Route follower (true trajectory)
# ----------------------------------------------------------------------------------------

def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _arc_step(x, y, yaw, v, w, dt):
    """Exact unicycle motion for constant ``(v, w)`` during ``dt``."""
    if abs(w) < 1e-9:
        return (x + v * dt * math.cos(yaw + 0.5 * w * dt),
                y + v * dt * math.sin(yaw + 0.5 * w * dt), yaw + w * dt)
    yaw2 = yaw + w * dt
    r = v / w
    return x + r * (math.sin(yaw2) - math.sin(yaw)), y - r * (math.cos(yaw2) - math.cos(yaw)), yaw2


class _Route(object):
    """A closed polyline resampled every ``ds`` metres, with arc-length look-ups."""

    def __init__(self, waypoints, ds=0.005):
        wp = np.asarray(waypoints, dtype=float)
        closed = np.vstack([wp, wp[:1]])
        seg = np.hypot(*np.diff(closed, axis=0).T)
        self.knots = np.concatenate([[0.0], np.cumsum(seg)])
        self.closed = closed
        self.length = float(self.knots[-1])
        n = max(int(math.ceil(self.length / ds)), 8)
        self.s = np.linspace(0.0, self.length, n, endpoint=False)
        self.xy = self.point(self.s)
        self.ds = self.length / n

    def point(self, s):
        """Route point(s) at arc length ``s`` (taken modulo the length)."""
        s = np.mod(np.asarray(s, dtype=float), self.length)
        return np.column_stack([np.interp(s, self.knots, self.closed[:, 0]),
                                np.interp(s, self.knots, self.closed[:, 1])])

    def project(self, xy, s_prev, back=0.1, ahead=0.5):
        """Unrolled arc length of the route point nearest ``xy`` near ``s_prev``."""
        cand = s_prev + np.arange(-back, ahead, self.ds)
        pts = self.point(cand)
        d2 = np.sum((pts - np.asarray(xy)) ** 2, axis=1)
        return float(cand[int(np.argmin(d2))])


def follow_route(world, laps=1, duration=None):
    """True trajectory of the robot following the world's closed route.

    Pure pursuit on the closed route: the robot starts at rest on the first waypoint
    with its yaw along the first segment; every odometry period it aims at the route
    point ``lookahead`` metres ahead of its projection, with curvature
    ``k = 2 sin(alpha) / d`` (``alpha`` the bearing and ``d`` the distance of that
    point); the target speed is ``min(speed, max_angular / |k|, sqrt(2 max_accel s_left))``
    (so it slows in the corners and brakes to a stop back on the first waypoint after
    ``laps`` laps), and ``v`` and ``w`` move towards their targets within the
    acceleration limits.  ``(v, w)`` stays constant over each odometry period and the
    pose is integrated exactly (circular arcs).

    Parameters
    ----------
    world : World
    laps : int or None
        Laps to drive; ``None`` means: keep driving until ``duration``.
    duration : float or None
        Length of the run, s.  ``None``: until the laps are done.  Otherwise the run is
        cut at ``duration`` or, if the laps end earlier, the robot stays parked until then.

    Returns
    -------
    t : ndarray, shape (N,)
        Odometry stamps, s, from 0 at the odometry rate.
    pose : ndarray, shape (N, 3)
        ``[x, y, yaw]`` at each stamp (yaw unwrapped: continuous, not wrapped to pi).
    twist : ndarray, shape (N, 2)
        ``[v, w]`` (m/s, rad/s) applied from ``t[k]`` to ``t[k + 1]``.
    lap_done : float
        Time when the last lap ended (``nan`` if it did not within ``duration``).
    """
    if laps is None and duration is None:
        raise ValueError('follow_route: give laps, duration or both')
    if laps is not None and laps < 1:
        raise ValueError('follow_route: laps must be >= 1, got %r' % (laps,))
    if duration is not None and not duration > 0.0:
        raise ValueError('follow_route: duration must be positive, got %r' % (duration,))
    rob = world.robot
    route = _Route(world.waypoints)
    dt = 1.0 / world.odom_rate
    s_total = float('inf') if laps is None else laps * route.length
    if duration is None:
        # generous safety limit: the laps at a tenth of the cruise speed
        n_max = int(math.ceil(10.0 * s_total / rob.speed / dt)) + 1
    else:
        n_max = int(math.floor(duration / dt + 1e-9)) + 1

    first = world.waypoints[1] - world.waypoints[0]
    x, y = float(world.waypoints[0, 0]), float(world.waypoints[0, 1])
    yaw = math.atan2(first[1], first[0])
    v = w = 0.0
    s = 0.0
    parked = False
    lap_done = float('nan')
    out_pose = []
    out_twist = []
    for k in range(n_max):
        if not parked:
            s = route.project((x, y), s)
            s_left = s_total - s
            if s_left < 0.005 or (s_left < 0.05 and v < 0.01 and abs(w) < 0.05):
                parked = True
                lap_done = k / world.odom_rate
        if parked:
            v_cmd = w_cmd = 0.0
            v = w = 0.0
        else:
            target = route.point(min(s + rob.lookahead, s_total))[0]
            dx, dy = target[0] - x, target[1] - y
            dist = math.hypot(dx, dy)
            alpha = _wrap(math.atan2(dy, dx) - yaw)
            kappa = 2.0 * math.sin(alpha) / max(dist, 1e-3)
            v_cmd = min(rob.speed, math.sqrt(2.0 * rob.max_accel * max(s_left, 0.0)))
            if abs(kappa) > 1e-9:
                v_cmd = min(v_cmd, rob.max_angular / abs(kappa))
            if abs(alpha) > 0.5 * math.pi:
                v_cmd = 0.0                           # target behind: turn on the spot
                w_cmd = math.copysign(rob.max_angular, alpha)
            else:
                w_cmd = max(-rob.max_angular, min(rob.max_angular, v_cmd * kappa))
            v += max(-rob.max_accel * dt, min(rob.max_accel * dt, v_cmd - v))
            w += max(-rob.max_angular_accel * dt, min(rob.max_angular_accel * dt, w_cmd - w))
            v = max(v, 0.0)
        out_pose.append((x, y, yaw))
        out_twist.append((v, w))
        if duration is None and parked:
            break
        x, y, yaw = _arc_step(x, y, yaw, v, w, dt)
    else:
        if duration is None:
            raise RuntimeError('follow_route: the robot did not finish %r laps of %.2f m in '
                               '%.0f s (world %r)' % (laps, route.length, n_max * dt, world.name))
    n = len(out_pose)
    return (np.arange(n) / world.odom_rate, np.array(out_pose).reshape(-1, 3),
            np.array(out_twist).reshape(-1, 2), lap_done)


# ----------------------------------------------------------------------------------------
# The run
# ----------------------------------------------------------------------------------------

class SimRun(object):
    """Result of :func:`simulate`: true trajectory and detection frames.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Odometry stamps, s (from 0, at ``odom_rate``).
    pose : ndarray, shape (N, 3)
        TRUE ``[x, y, yaw]`` of ``base_link`` in the world frame (yaw unwrapped).
    twist : ndarray, shape (N, 2)
        TRUE ``[v, w]`` (m/s, rad/s) in ``base_link``, constant from ``t[k]`` to ``t[k+1]``.
    det_t : ndarray, shape (F,)
        Detection frame stamps, s (at ``detection_rate``; every frame, even empty ones).
    det_pose : ndarray, shape (F, 3)
        TRUE robot pose at each frame stamp.
    det_frame : ndarray of int, shape (D,)
        Frame index of each detection (non-decreasing).
    det_id : ndarray of int, shape (D,)
        Marker id of each detection.
    det_xyz : ndarray, shape (D, 3)
        MEASURED optical position (bias, noise, outliers applied), m.
    det_true_xyz : ndarray, shape (D, 3)
        TRUE optical position (for a false detection: the position it was reported at).
    det_flag : ndarray of int, shape (D,)
        ``FLAG_TRUE``, ``FLAG_OUTLIER`` or ``FLAG_FALSE``.
    marker_ids : ndarray of int, shape (M,)
    marker_xyz : ndarray, shape (M, 3)
        The world's markers (ground-truth map), m.
    camera_T : ndarray, shape (4, 4)
        ``base_link <- optical`` transform (see :func:`camera_mount_matrix`).
    meta : dict
        ``world, source, seed, laps, duration, bias, noise, odom_rate, detection_rate,
        route_length, lap_done, frame_id, camera_frame_id``.
    """

    _ARRAYS = ('t', 'pose', 'twist', 'det_t', 'det_pose', 'det_frame', 'det_id', 'det_xyz',
               'det_true_xyz', 'det_flag', 'marker_ids', 'marker_xyz', 'camera_T')

    def __init__(self, **kwargs):
        for name in self._ARRAYS:
            setattr(self, name, np.asarray(kwargs.pop(name)))
        self.meta = dict(kwargs.pop('meta', {}))
        if kwargs:
            raise TypeError('SimRun: unexpected fields %r' % sorted(kwargs))

    @property
    def x(self):
        """ndarray, shape (N,): true x, m."""
        return self.pose[:, 0]

    @property
    def y(self):
        """ndarray, shape (N,): true y, m."""
        return self.pose[:, 1]

    @property
    def yaw(self):
        """ndarray, shape (N,): true yaw (unwrapped), rad."""
        return self.pose[:, 2]

    @property
    def v(self):
        """ndarray, shape (N,): true linear speed, m/s."""
        return self.twist[:, 0]

    @property
    def w(self):
        """ndarray, shape (N,): true angular speed, rad/s."""
        return self.twist[:, 1]

    def frame(self, k):
        """Detections of frame ``k``.

        Returns
        -------
        stamp : float
        detections : list of (int, float, float, float)
            ``(id, x, y, z)`` measured, optical frame.
        """
        lo, hi = np.searchsorted(self.det_frame, [k, k + 1])
        return float(self.det_t[k]), [
            (int(self.det_id[i]),) + tuple(float(c) for c in self.det_xyz[i])
            for i in range(lo, hi)]

    def frames(self):
        """Iterate ``(stamp, [(id, x, y, z), ...])`` over every detection frame."""
        for k in range(len(self.det_t)):
            yield self.frame(k)

    def detection_counts(self, genuine_only=True):
        """Number of detections per marker id.

        Returns
        -------
        OrderedDict
            ``{id: count}`` for every marker of the world (0 if never seen), in the
            world's order, plus false-detection ids when ``genuine_only`` is False.
        """
        mask = self.det_flag != FLAG_FALSE if genuine_only else np.ones(len(self.det_id), bool)
        counts = OrderedDict((int(i), 0) for i in self.marker_ids)
        ids, n = np.unique(self.det_id[mask], return_counts=True)
        for i, c in zip(ids, n):
            counts[int(i)] = int(c)
        return counts

    def to_dict(self):
        """All arrays plus ``meta`` (a dict), the format :meth:`from_dict` reads."""
        d = dict((name, getattr(self, name)) for name in self._ARRAYS)
        d['meta'] = dict(self.meta)
        return d

    @classmethod
    def from_dict(cls, d):
        """Rebuild a run from :meth:`to_dict` output."""
        return cls(**dict(d))

    def save(self, path):
        """Write the run to ``path`` as a compressed ``.npz`` (``meta`` stored as YAML)."""
        d = dict((name, getattr(self, name)) for name in self._ARRAYS)
        d['meta_yaml'] = np.array(yaml.safe_dump(self.meta, default_flow_style=False))
        np.savez_compressed(path, **d)

    @classmethod
    def load(cls, path):
        """Read a run written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as z:
            d = dict((name, z[name]) for name in cls._ARRAYS)
            d['meta'] = yaml.safe_load(str(z['meta_yaml']))
        return cls(**d)

    def __repr__(self):
        return 'SimRun(world=%r, seed=%r, %.1f s, %d odom, %d frames, %d detections)' % (
            self.meta.get('world'), self.meta.get('seed'), self.t[-1] if len(self.t) else 0.0,
            len(self.t), len(self.det_t), len(self.det_id))


def _pose_at(t, pose, twist, times, rate):
    """True poses at ``times`` by exact integration from the preceding odometry sample."""
    out = np.empty((len(times), 3))
    n = len(t)
    for j, tj in enumerate(times):
        k = min(int(math.floor(tj * rate + 1e-9)), n - 1)
        tau = tj - t[k]
        out[j] = _arc_step(pose[k, 0], pose[k, 1], pose[k, 2], twist[k, 0], twist[k, 1], tau)
    return out


def simulate(world, seed=0, duration=None, laps=1, noise=None, bias=None,
             outlier_probability=None, false_rate=None):
    """Simulate a run on ``world``.

    Parameters
    ----------
    world : World
    seed : int
        Seed of ``np.random.default_rng`` (the trajectory itself is deterministic).
    duration : float or None
        Length of the run, s (see :func:`follow_route`).
    laps : int or None
        Laps of the route to drive.
    noise, bias : bool or None
        Override the world's Gaussian-noise / camera-bias switches (``None``: keep).
    outlier_probability, false_rate : float or None
        Override the world's outlier probability per detection and false-detection
        probability per frame (``None``: keep; both 0 in the bundled worlds).

    Returns
    -------
    SimRun
    """
    nm = world.noise
    use_noise = nm.noise if noise is None else bool(noise)
    use_bias = nm.bias if bias is None else bool(bias)
    p_out = nm.outlier_probability if outlier_probability is None else float(outlier_probability)
    p_false = nm.false_rate if false_rate is None else float(false_rate)
    cam = world.camera

    t, pose, twist, lap_done = follow_route(world, laps=laps, duration=duration)
    t_end = float(t[-1])
    n_frames = int(math.floor(t_end * world.detection_rate + 1e-9)) + 1
    det_t = np.arange(n_frames) / world.detection_rate
    det_pose = _pose_at(t, pose, twist, det_t, world.odom_rate)

    positions = world.marker_positions
    normals = world.marker_normals
    ids = world.marker_ids
    frames, det_id, true_xyz = [], [], []
    for k in range(n_frames):
        seen, opt = visibility(det_pose[k], cam, positions, normals)
        for i in np.nonzero(seen)[0]:
            frames.append(k)
            det_id.append(ids[i])
            true_xyz.append(opt[i])
    det_frame = np.array(frames, dtype=int)
    det_id = np.array(det_id, dtype=int)
    true_xyz = np.array(true_xyz, dtype=float).reshape(-1, 3)

    ss = np.random.SeedSequence(seed)
    rng_noise, rng_out, rng_false = [np.random.default_rng(s) for s in ss.spawn(3)]

    meas = true_xyz.copy()
    if use_bias and len(meas):
        meas[:, 0], meas[:, 2] = invert_correction(nm.poly_x, nm.poly_z,
                                                   true_xyz[:, 0], true_xyz[:, 2])
    if use_noise and len(meas):
        meas += rng_noise.standard_normal(meas.shape) * sigma_model(nm, true_xyz)
    flags = np.zeros(len(det_id), dtype=int)
    if p_out > 0.0 and len(meas):
        hit = rng_out.random(len(meas)) < p_out
        meas[hit] += rng_out.standard_normal((int(hit.sum()), 3)) * nm.outlier_sigma
        flags[hit] = FLAG_OUTLIER

    if p_false > 0.0:
        ghost_frames = np.nonzero(rng_false.random(n_frames) < p_false)[0]
        if len(ghost_frames):
            g = len(ghost_frames)
            half = 0.5 * cam.fov_horizontal
            r = rng_false.uniform(max(cam.min_range, 0.3), cam.max_range, g)
            bearing = rng_false.uniform(-half, half, g)
            x, z = r * np.sin(bearing), r * np.cos(bearing)
            y = rng_false.uniform(-0.1, 0.1, g)
            gid = np.array(_draw_false_ids(nm, rng_false, g), dtype=int)
            ghost = np.column_stack([x, y, z])
            det_frame = np.concatenate([det_frame, ghost_frames])
            det_id = np.concatenate([det_id, gid])
            true_xyz = np.vstack([true_xyz, ghost])
            meas = np.vstack([meas, ghost])
            flags = np.concatenate([flags, np.full(g, FLAG_FALSE, dtype=int)])
            order = np.argsort(det_frame, kind='mergesort')
            det_frame, det_id, true_xyz, meas, flags = (
                det_frame[order], det_id[order], true_xyz[order], meas[order], flags[order])

    meta = {
        'world': world.name, 'source': os.path.basename(str(world.source)),
        'seed': int(seed), 'laps': None if laps is None else int(laps),
        'duration': None if duration is None else float(duration),
        'bias': bool(use_bias), 'noise': bool(use_noise),
        'outlier_probability': float(p_out), 'false_rate': float(p_false),
        'odom_rate': world.odom_rate, 'detection_rate': world.detection_rate,
        'route_length': world.route_length(),
        'lap_done': None if math.isnan(lap_done) else float(lap_done),
        'frame_id': world.frame_id, 'camera_frame_id': cam.frame_id,
    }
    return SimRun(t=t, pose=pose, twist=twist, det_t=det_t, det_pose=det_pose,
                  det_frame=det_frame, det_id=det_id, det_xyz=meas, det_true_xyz=true_xyz,
                  det_flag=flags, marker_ids=ids, marker_xyz=positions,
                  camera_T=camera_mount_matrix(cam), meta=meta)


def _draw_false_ids(noise, rng, n):
    """Draw ``n`` false-detection ids uniformly from ``noise.false_ids``."""
    return [noise.false_ids[i] for i in rng.integers(0, len(noise.false_ids), n)]
