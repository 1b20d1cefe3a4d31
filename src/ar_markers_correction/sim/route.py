"""Route follower of the simulator: the TRUE trajectory of the robot on a world's closed route.

:func:`follow_route` drives a differential-drive robot (limits of a
:class:`~ar_markers_correction.sim.world.RobotModel`) round the closed polyline of a world's
waypoints with a pure-pursuit controller, at the world's odometry rate: the twist ``[v, w]``
is constant over each odometry period and the pose ``[x, y, yaw]`` (yaw unwrapped) is
integrated exactly along circular arcs (:func:`arc_step`); :func:`pose_at` evaluates that
trajectory between the samples.  Everything is deterministic (no random draws).

ROS-free, numpy only.
"""

import math

import numpy as np

from ar_markers_correction.filters.angles import wrap_angle

__all__ = ['arc_step', 'pose_at', 'follow_route']


def arc_step(x, y, yaw, v, w, dt):
    """Exact unicycle motion for constant ``(v, w)`` during ``dt``; returns ``(x, y, yaw)``."""
    if abs(w) < 1e-9:
        return (x + v * dt * math.cos(yaw + 0.5 * w * dt),
                y + v * dt * math.sin(yaw + 0.5 * w * dt), yaw + w * dt)
    yaw2 = yaw + w * dt
    r = v / w
    return x + r * (math.sin(yaw2) - math.sin(yaw)), y - r * (math.cos(yaw2) - math.cos(yaw)), yaw2


def pose_at(t, pose, twist, times, rate):
    """True poses at ``times`` by exact integration from the preceding odometry sample.

    Parameters
    ----------
    t, pose, twist : ndarray, shapes (N,), (N, 3), (N, 2)
        A trajectory of :func:`follow_route`.
    times : sequence of float
        Stamps, s, from 0 (beyond ``t[-1]`` the last sample's twist is extrapolated).
    rate : float
        The odometry rate of ``t``, Hz.

    Returns
    -------
    ndarray, shape (len(times), 3)
    """
    out = np.empty((len(times), 3))
    n = len(t)
    for j, tj in enumerate(times):
        k = min(int(math.floor(tj * rate + 1e-9)), n - 1)
        tau = tj - t[k]
        out[j] = arc_step(pose[k, 0], pose[k, 1], pose[k, 2], twist[k, 0], twist[k, 1], tau)
    return out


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


def _check_arguments(laps, duration):
    """Raise ValueError unless ``laps`` (>= 1) or ``duration`` (> 0) or both are given."""
    if laps is None and duration is None:
        raise ValueError('follow_route: give laps, duration or both')
    if laps is not None and laps < 1:
        raise ValueError('follow_route: laps must be >= 1, got %r' % (laps,))
    if duration is not None and not duration > 0.0:
        raise ValueError('follow_route: duration must be positive, got %r' % (duration,))


def _pursuit_command(route, rob, x, y, yaw, s, s_total, s_left):
    """Pure-pursuit target ``(v_cmd, w_cmd)`` from pose ``(x, y, yaw)`` at arc length ``s``."""
    target = route.point(min(s + rob.lookahead, s_total))[0]
    dx, dy = target[0] - x, target[1] - y
    dist = math.hypot(dx, dy)
    alpha = wrap_angle(math.atan2(dy, dx) - yaw)
    kappa = 2.0 * math.sin(alpha) / max(dist, 1e-3)
    v_cmd = min(rob.speed, math.sqrt(2.0 * rob.max_accel * max(s_left, 0.0)))
    if abs(kappa) > 1e-9:
        v_cmd = min(v_cmd, rob.max_angular / abs(kappa))
    if abs(alpha) > 0.5 * math.pi:
        v_cmd = 0.0                           # target behind: turn on the spot
        w_cmd = math.copysign(rob.max_angular, alpha)
    else:
        w_cmd = max(-rob.max_angular, min(rob.max_angular, v_cmd * kappa))
    return v_cmd, w_cmd


def _accelerate(rob, dt, v, w, v_cmd, w_cmd):
    """``(v, w)`` moved towards ``(v_cmd, w_cmd)`` within the acceleration limits (v >= 0)."""
    v += max(-rob.max_accel * dt, min(rob.max_accel * dt, v_cmd - v))
    w += max(-rob.max_angular_accel * dt, min(rob.max_angular_accel * dt, w_cmd - w))
    return max(v, 0.0), w


def _drive(world, route, s_total, n_steps, stop_when_parked):
    """Run the follower for at most ``n_steps`` odometry periods.

    Returns the lists of poses and twists, the time the robot parked (``nan`` if it did
    not) and whether it stopped early because it parked (``stop_when_parked``).
    """
    rob = world.robot
    dt = 1.0 / world.odom_rate
    first = world.waypoints[1] - world.waypoints[0]
    x, y = float(world.waypoints[0, 0]), float(world.waypoints[0, 1])
    yaw = math.atan2(first[1], first[0])
    v = w = 0.0
    s = 0.0
    parked = False
    lap_done = float('nan')
    out_pose, out_twist = [], []
    for k in range(n_steps):
        if not parked:
            s = route.project((x, y), s)
            s_left = s_total - s
            if s_left < 0.005 or (s_left < 0.05 and v < 0.01 and abs(w) < 0.05):
                parked = True
                lap_done = k / world.odom_rate
        if parked:
            v = w = 0.0
        else:
            v_cmd, w_cmd = _pursuit_command(route, rob, x, y, yaw, s, s_total, s_left)
            v, w = _accelerate(rob, dt, v, w, v_cmd, w_cmd)
        out_pose.append((x, y, yaw))
        out_twist.append((v, w))
        if stop_when_parked and parked:
            return out_pose, out_twist, lap_done, True
        x, y, yaw = arc_step(x, y, yaw, v, w, dt)
    return out_pose, out_twist, lap_done, False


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

    Raises
    ------
    ValueError
        If neither ``laps`` nor ``duration`` is given, ``laps < 1`` or ``duration <= 0``.
    RuntimeError
        If, without ``duration``, the laps take ten times longer than at cruise speed.
    """
    _check_arguments(laps, duration)
    route = _Route(world.waypoints)
    dt = 1.0 / world.odom_rate
    s_total = float('inf') if laps is None else laps * route.length
    if duration is None:
        # generous safety limit: the laps at a tenth of the cruise speed
        n_max = int(math.ceil(10.0 * s_total / world.robot.speed / dt)) + 1
    else:
        n_max = int(math.floor(duration / dt + 1e-9)) + 1
    out_pose, out_twist, lap_done, parked = _drive(world, route, s_total, n_max,
                                                   stop_when_parked=duration is None)
    if duration is None and not parked:
        raise RuntimeError('follow_route: the robot did not finish %r laps of %.2f m in '
                           '%.0f s (world %r)' % (laps, route.length, n_max * dt, world.name))
    n = len(out_pose)
    return (np.arange(n) / world.odom_rate, np.array(out_pose).reshape(-1, 3),
            np.array(out_twist).reshape(-1, 2), lap_done)
