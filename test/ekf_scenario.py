"""A scripted run for the turtlebotEKF rostest (test/check_ekf.py); numpy only, no ROS.

The robot drives a loop (a wobbly circle of radius ~1 m around (0, 1)) for ``DURATION`` s of
stamps among six ArUco landmarks, starting at the origin heading +x. It produces what the
EKF node consumes:

* odometry at 50 Hz as odomNoise would publish it: the true twist plus seeded Gaussian noise
  (σv 0.07 m/s, σw 0.06 rad/s, SPEC) and the pose dead-reckoned from the noisy twist
  (forward Euler, heading at the step start, as odom_noise.py);
* marker frames at 10 Hz, stamped ``FRAME_LAG`` s before the odometry message they follow
  (the corrector's latency), holding the landmarks in the camera's view (≤ ``MAX_RANGE`` m,
  within ±``HALF_FOV`` of the heading) in base_link with the corrector's σ model: forward
  σ = poly2(polyZ_dev, d), lateral σ = max(poly2(polyX_dev, |l|), 0.001) (SPEC), and noise
  drawn with those σ.

The truth is integrated exactly (constant twist over each 0.02 s step: an arc).
"""
import math

import numpy as np

T0 = 1000.0            # s, first stamp
ODOM_DT = 0.02         # s, 50 Hz
DURATION = 40.0        # s of stamps
FRAME_EVERY = 5        # odometry messages per marker frame (10 Hz)
FRAME_LAG = 0.03       # s, image stamp before the odometry message it follows
SIGMA_V, SIGMA_W = 0.07, 0.06
MAX_RANGE = 4.0        # m
MIN_RANGE = 0.3        # m
HALF_FOV = math.radians(31.0)
POLY_X_DEV = (-0.0016, 0.00828, 0.0)
POLY_Z_DEV = (0.0009857, 0.006637, 0.0)
SIGMA_FLOOR = 0.001

#: id -> (x, y) in the map frame (m)
LANDMARKS = {
    16: (2.4, 0.6),
    17: (1.6, 2.9),
    18: (-0.6, 3.2),
    19: (-2.3, 1.4),
    20: (-1.4, -1.3),
    21: (1.1, -1.5),
}


def true_twist(t):
    """v (m/s), w (rad/s) at t seconds after the start."""
    return 0.25 + 0.05 * math.sin(0.3 * t), 0.25 + 0.08 * math.sin(0.17 * t + 0.5)


def arc(pose, v, w, dt):
    """Exact constant-twist motion over dt."""
    x, y, th = pose
    if abs(w) < 1e-12:
        return np.array([x + v * dt * math.cos(th), y + v * dt * math.sin(th), th])
    th2 = th + w * dt
    return np.array([x + v / w * (math.sin(th2) - math.sin(th)),
                     y - v / w * (math.cos(th2) - math.cos(th)), th2])


def wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def poly2(p, v):
    return p[0] * v * v + p[1] * v + p[2]


def truth_at(truth_t, truth_pose, t):
    """Truth pose at any t inside the run (arc from the sample before t)."""
    k = int(math.floor((t - truth_t[0]) / ODOM_DT + 1e-9))
    k = min(max(k, 0), len(truth_t) - 1)
    v, w = true_twist(truth_t[k] - T0)
    return arc(truth_pose[k], v, w, t - truth_t[k])


def visible(pose, landmarks=LANDMARKS):
    """[(id, [forward, left] in base_link)] of the landmarks in view from pose."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = []
    for mid, (lx, ly) in sorted(landmarks.items()):
        dx, dy = lx - pose[0], ly - pose[1]
        fx, fy = c * dx + s * dy, -s * dx + c * dy
        d = math.hypot(fx, fy)
        if MIN_RANGE <= d <= MAX_RANGE and fx > 0 and abs(math.atan2(fy, fx)) <= HALF_FOV:
            out.append((mid, np.array([fx, fy])))
    return out


def deviation(p):
    """(σ forward, σ left) of a base_link point, the corrector's model (SPEC)."""
    return (max(poly2(POLY_Z_DEV, abs(p[0])), SIGMA_FLOOR),
            max(poly2(POLY_X_DEV, abs(p[1])), SIGMA_FLOOR))


def make_run(seed=7, duration=DURATION):
    """The scripted run.

    Returns
    -------
    dict with
    odom : list of (stamp, v_noisy, w_noisy, x, y, yaw)   dead-reckoned pose in odom_noise
    truth : (stamps (N,), poses (N, 3))                     at the odometry stamps
    frames : list of (after_index, stamp, [(id, xy (2,), sigma (2,))])
        a frame is sent after odometry message ``after_index``.
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration / ODOM_DT)) + 1
    stamps = T0 + ODOM_DT * np.arange(n)
    truth = np.zeros((n, 3))
    odom = []
    dr = np.zeros(3)
    for k in range(n):
        if k > 0:
            v, w = true_twist(stamps[k - 1] - T0)
            truth[k] = arc(truth[k - 1], v, w, ODOM_DT)
        v, w = true_twist(stamps[k] - T0)
        nv = v + SIGMA_V * rng.standard_normal()
        nw = w + SIGMA_W * rng.standard_normal()
        if k > 0:   # odomNoise integrates the twist of the message that ends the step
            dt = stamps[k] - stamps[k - 1]
            dr = np.array([dr[0] + nv * math.cos(dr[2]) * dt, dr[1] + nv * math.sin(dr[2]) * dt,
                           wrap(dr[2] + nw * dt)])
        odom.append((float(stamps[k]), float(nv), float(nw), float(dr[0]), float(dr[1]),
                     float(dr[2])))
    frames = []
    for k in range(FRAME_EVERY, n, FRAME_EVERY):
        t = float(stamps[k]) - FRAME_LAG
        pose = truth_at(stamps, truth, t)
        seen = []
        for mid, p in visible(pose):
            sig = np.array(deviation(p))
            seen.append((mid, p + sig * rng.standard_normal(2), sig))
        frames.append((k, t, seen))
    return {'odom': odom, 'truth': (stamps, truth), 'frames': frames}
