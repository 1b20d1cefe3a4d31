"""World description of the simulator: markers, closed route, robot, camera, noise, rates.

A world is one of the thesis' two test environments, described by a YAML file
(``config/worlds/*.yaml``; ``cirs_real.yaml`` documents every key).  :func:`load_world`
reads such a file and :func:`world_from_dict` validates the parsed mapping into a
:class:`World` made of :class:`Marker`, :class:`RobotModel`, :class:`CameraModel` and
:class:`NoiseModel` objects, with SI units and radians throughout (the file gives angles
in degrees).  Every validation failure raises :class:`WorldError` with a message that
names the input (the file or ``source``) and the dotted path of the offending key.

ROS-free: numpy and PyYAML only.

Examples
--------
>>> world = load_world('config/worlds/cirs_real.yaml')      # doctest: +SKIP
>>> world.marker(19).position                               # doctest: +SKIP
array([2.76, 0.76, 0.25])
"""

import math
import os

import numpy as np
import yaml

from ar_markers_correction.core.calibration_model import (
    DEFAULT_SIGMA_FLOOR, DEFAULT_SIGMA_Y, THESIS_POLY_X, THESIS_POLY_X_DEV, THESIS_POLY_Z,
    THESIS_POLY_Z_DEV, CalibrationModel)

__all__ = ['WorldError', 'Marker', 'RobotModel', 'CameraModel', 'NoiseModel', 'World',
           'load_world', 'world_from_dict']


class WorldError(ValueError):
    """A world description (YAML file or dict) is missing a key or has a bad value."""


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


# Validation of the YAML mapping: each helper below checks one part of it; ``where`` is the
# dotted path of that part in the input (``<source>.camera.mount``), the prefix of every error
# message.

#: ``RobotModel`` argument <- key of ``robot``; every one a required positive number.
_ROBOT_KEYS = (('speed', 'speed_mps'), ('max_angular', 'max_angular_rad_s'),
               ('max_accel', 'max_accel_mps2'), ('max_angular_accel', 'max_angular_accel_rad_s2'),
               ('lookahead', 'lookahead_m'))
#: Keys of ``camera.mount``: the position (required, m) and the angles (default 0, degrees).
_MOUNT_XYZ_KEYS = ('x_m', 'y_m', 'z_m')
_MOUNT_RPY_KEYS = ('roll_deg', 'pitch_deg', 'yaw_deg')
#: ``(key of camera, upper bound, whether the bound is allowed)`` of the camera angles, degrees;
#: every one must also be above 0.
_CAMERA_ANGLE_KEYS = (('fov_horizontal_deg', 180.0, False), ('fov_vertical_deg', 180.0, False),
                      ('max_viewing_angle_deg', 90.0, True))
#: Keys of ``noise`` holding a probability (default 0).
_PROBABILITY_KEYS = ('outlier_probability', 'false_detection_rate_per_frame')
#: Keys of ``rates``, Hz; both required and positive.
_RATE_KEYS = ('odom_hz', 'detection_hz')


def _get(d, key, where, kind=None, default=KeyError):
    """Fetch ``d[key]`` with a clear error naming the input and what was expected.

    ``kind`` (``float``, ``int``, ``bool`` or ``None`` for any value) is checked and
    converted; a missing key returns ``default`` unless that is ``KeyError`` (required).
    """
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


def _int_list(value, where, non_empty=False):
    if (not isinstance(value, list) or (non_empty and not value) or
            any(isinstance(i, bool) or not isinstance(i, int) for i in value)):
        raise WorldError('%s: expected a %slist of integers, got %r'
                         % (where, 'non-empty ' if non_empty else '', value))
    return value


def _markers(d, w):
    """The markers of ``d['markers']`` (ids unique)."""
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
    return markers


def _accepted_ids(d, w, ids):
    """``d['accepted_ids']`` (None when absent), which must cover the marker ``ids``."""
    accepted = _get(d, 'accepted_ids', w, None, None)
    if accepted is not None:
        _int_list(accepted, w + '.accepted_ids')
        missing = sorted(set(ids) - set(accepted))
        if missing:
            raise WorldError('%s.accepted_ids: does not cover marker ids %r' % (w, missing))
    return accepted


def _waypoints(route, where):
    """ndarray (K, 2) of ``route['waypoints']``: at least 3 distinct points, not repeating
    the first at the end, no zero-length segment on the closed polyline."""
    raw_wp = _get(route, 'waypoints', where)
    where = where + '.waypoints'
    if not isinstance(raw_wp, list) or len(raw_wp) < 3:
        raise WorldError('%s: expected a list of at least 3 [x, y] points' % where)
    waypoints = np.array([_number_list(p, '%s[%d]' % (where, i), 2)
                          for i, p in enumerate(raw_wp)])
    if np.allclose(waypoints[0], waypoints[-1]):
        waypoints = waypoints[:-1]          # the route is closed anyway
    seg = np.hypot(*np.diff(np.vstack([waypoints, waypoints[:1]]), axis=0).T)
    if np.any(seg < 1e-6):
        raise WorldError('%s: segment %d has zero length' % (where, int(np.argmin(seg))))
    if len(waypoints) < 3:
        raise WorldError('%s: expected at least 3 distinct points' % where)
    return waypoints


def _robot(r, where):
    """:class:`RobotModel` of the ``robot`` mapping (:data:`_ROBOT_KEYS`)."""
    return RobotModel(**dict(
        (arg, _positive(_get(r, key, where, float), '%s.%s' % (where, key)))
        for arg, key in _ROBOT_KEYS))


def _camera(c, where):
    """:class:`CameraModel` of the ``camera`` mapping (angle limits in
    :data:`_CAMERA_ANGLE_KEYS`, ``0 <= min_range_m < max_range_m``)."""
    mount = _get(c, 'mount', where)
    angles = {}
    for key, high, closed in _CAMERA_ANGLE_KEYS:
        val = _get(c, key, where, float)
        if not (0.0 < val <= high if closed else 0.0 < val < high):
            raise WorldError('%s.%s: expected a value in (0, %g%s, got %r'
                             % (where, key, high, ']' if closed else ')', val))
        angles[key] = math.radians(val)
    min_range = _get(c, 'min_range_m', where, float, 0.0)
    max_range = _positive(_get(c, 'max_range_m', where, float), where + '.max_range_m')
    if not 0.0 <= min_range < max_range:
        raise WorldError('%s: expected 0 <= min_range_m < max_range_m, got %r and %r'
                         % (where, min_range, max_range))
    wm = where + '.mount'
    return CameraModel(
        mount_xyz=[_get(mount, k, wm, float) for k in _MOUNT_XYZ_KEYS],
        mount_rpy=[math.radians(_get(mount, k, wm, float, 0.0)) for k in _MOUNT_RPY_KEYS],
        fov_horizontal=angles['fov_horizontal_deg'], fov_vertical=angles['fov_vertical_deg'],
        min_range=min_range, max_range=max_range,
        max_viewing_angle=angles['max_viewing_angle_deg'],
        frame_id=str(_get(c, 'frame_id', where, None, 'camera_color_optical_frame')))


def _bias(b, where, base_dir):
    """``(enabled, poly_x, poly_z)`` of ``noise.bias``: the surfaces of its
    ``calibration_file`` (relative to ``base_dir``), its inline ``poly_x`` / ``poly_z``
    (not both), or the thesis'."""
    enabled = _get(b, 'enabled', where, bool)
    poly_x, poly_z = list(THESIS_POLY_X), list(THESIS_POLY_Z)
    cal_file = _get(b, 'calibration_file', where, None, None)
    if cal_file is not None:
        cal_path = str(cal_file)
        if not os.path.isabs(cal_path) and base_dir is not None:
            cal_path = os.path.join(base_dir, cal_path)
        try:
            cal = CalibrationModel.from_yaml(cal_path, ignore_unknown=True)
        except (IOError, OSError, ValueError) as e:
            raise WorldError('%s.calibration_file: cannot load %r (%s)' % (where, cal_path, e))
        poly_x, poly_z = list(cal.polyX), list(cal.polyZ)
    if 'poly_x' in b or 'poly_z' in b:
        if cal_file is not None:
            raise WorldError('%s: give either calibration_file or poly_x / poly_z, not both'
                             % where)
        poly_x = _number_list(_get(b, 'poly_x', where), where + '.poly_x', 9)
        poly_z = _number_list(_get(b, 'poly_z', where), where + '.poly_z', 9)
    return enabled, poly_x, poly_z


def _noise(n, where, base_dir):
    """:class:`NoiseModel` of the ``noise`` mapping (probabilities in [0, 1])."""
    bias_on, poly_x, poly_z = _bias(_get(n, 'bias', where), where + '.bias', base_dir)
    false_ids = _int_list(_get(n, 'false_detection_ids', where, None, [30]),
                          where + '.false_detection_ids', non_empty=True)
    probs = {}
    for key in _PROBABILITY_KEYS:
        probs[key] = _get(n, key, where, float, 0.0)
        if not 0.0 <= probs[key] <= 1.0:
            raise WorldError('%s.%s: expected a probability in [0, 1], got %r'
                             % (where, key, probs[key]))
    return NoiseModel(
        bias=bias_on, poly_x=poly_x, poly_z=poly_z,
        noise=_get(n, 'enabled', where, bool),
        sigma_x_poly2=_number_list(_get(n, 'sigma_x_poly2', where), where + '.sigma_x_poly2', 3),
        sigma_z_poly2=_number_list(_get(n, 'sigma_z_poly2', where), where + '.sigma_z_poly2', 3),
        sigma_y=_get(n, 'sigma_y_m', where, float),
        sigma_floor=_get(n, 'sigma_floor_m', where, float, DEFAULT_SIGMA_FLOOR),
        outlier_probability=probs['outlier_probability'],
        outlier_sigma=_get(n, 'outlier_sigma_m', where, float, 0.3),
        false_rate=probs['false_detection_rate_per_frame'],
        false_ids=false_ids)


def _rates(rates, where):
    """``(odom_hz, detection_hz)`` of the ``rates`` mapping (:data:`_RATE_KEYS`)."""
    return tuple(_positive(_get(rates, key, where, float), '%s.%s' % (where, key))
                 for key in _RATE_KEYS)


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
    markers = _markers(d, w)
    accepted = _accepted_ids(d, w, [m.id for m in markers])
    waypoints = _waypoints(_get(d, 'route', w), w + '.route')
    robot = _robot(_get(d, 'robot', w), w + '.robot')
    camera = _camera(_get(d, 'camera', w), w + '.camera')
    noise = _noise(_get(d, 'noise', w), w + '.noise', base_dir)
    odom_rate, det_rate = _rates(_get(d, 'rates', w), w + '.rates')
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
