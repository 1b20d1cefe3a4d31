#!/usr/bin/env python3
"""rostest checker of the odometry noise node (odomNoise.py, node ``odomNoise``).

Started by ``test/odom_noise.test`` with a fixed seed. The checker publishes N /odom messages
with explicit stamps 0.02 s apart (one gap of 0.5 s to exercise the 0.1 s dt cap) and a known
varying twist, never more than WINDOW of them unanswered (so no queue can overflow), collects
/odomNoise and checks

* one output per input, same stamps, frame ``odom_noise`` / child ``base_link``;
* the injected noise (noisy - true twist): std devs 0.07 m/s and 0.06 rad/s within a tolerance
  that 0.08 / 0.05 would fail, means ~0, v and w noise uncorrelated;
* the pose equals the checker's own forward-Euler integration of the *published* noisy twists
  (heading at the step start, dt from the stamps, capped at 0.1 s) to 1e-9;
* the pose covariance: symmetric, non-zero, growing, and equal to the checker's own
  first-order propagation of diag(σv², σw²) (the formula documented in odom_noise.py);
* reproducibility: ``OdomNoiseInjector`` with the same seed gives the same noisy values;
* a NaN twist and an out-of-order stamp are dropped and the node stays alive;
* while every message is refused (a twist of 1e9 m/s) the /odom input's /diagnostics status
  is ERROR naming the reason, and the next good messages are used again (status OK).
"""
import math
import sys
import threading
import time
import unittest

import numpy as np
import rosnode
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry

from ar_markers_correction.core.odom_noise import OdomNoiseInjector
from rostest_helpers import wait_for_publisher_connections, wait_for_subscriber_on_node

NODE = '/odomNoise'
N = 3000
DT = 0.02
T0 = 1000.0
GAP_AT = 1500          # stamp k >= GAP_AT is shifted by GAP s: one step of 0.52 s, capped at 0.1
GAP = 0.5
WINDOW = 40            # unanswered messages allowed in flight (node queues are 100 / 50)
SIGMA_V, SIGMA_W, MAX_DT = 0.07, 0.06, 0.1
# tolerance on an estimated std dev from N samples: SE = sigma / sqrt(2 N) ~ 0.0009 / 0.0008;
# 0.004 is > 4 SE, yet 0.08 and 0.05 (0.01 away) fail it
STD_TOL = 0.004


def true_twist(t):
    """A known, varying twist (m/s, rad/s) at time t (s) since the start."""
    return 0.25 + 0.15 * math.sin(0.4 * t), 0.5 * math.cos(0.23 * t) + 0.1 * math.sin(1.3 * t)


def stamp_of(k):
    return T0 + k * DT + (GAP if k >= GAP_AT else 0.0)


def wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def odom(stamp, v, w):
    m = Odometry()
    m.header.stamp = rospy.Time.from_sec(stamp)
    m.header.frame_id = 'odom'
    m.child_frame_id = 'base_footprint'
    m.twist.twist.linear.x = v
    m.twist.twist.angular.z = w
    m.pose.pose.orientation.w = 1.0
    return m


class TestOdomNoiseNode(unittest.TestCase):

    def setUp(self):
        self.lock = threading.Lock()
        self.outputs = []
        self.sub = rospy.Subscriber('/odomNoise', Odometry, self._on_out, queue_size=10000)
        self.pub = rospy.Publisher('/odom', Odometry, queue_size=1000)
        wait_for_publisher_connections(self.pub)
        wait_for_subscriber_on_node(NODE, '/odomNoise')

    def _on_out(self, msg):
        with self.lock:
            self.outputs.append(msg)

    def _count(self):
        with self.lock:
            return len(self.outputs)

    def _wait(self, cond, timeout, what):
        end = time.time() + timeout
        while time.time() < end and not rospy.is_shutdown():
            if cond():
                return
            time.sleep(0.002)
        self.fail('timed out after %.0f s waiting for %s' % (timeout, what))

    def test_odom_noise(self):
        seed = rospy.get_param(NODE + '/seed')
        self.assertGreaterEqual(seed, 0, 'the test needs a fixed seed')
        inputs = []
        for k in range(N):
            t = stamp_of(k)
            inputs.append((t,) + true_twist(t - T0))

        # -- publish without losing anything -----------------------------------------
        t_start = time.time()
        for k, (t, v, w) in enumerate(inputs):
            self._wait(lambda: k - self._count() < WINDOW, 10.0,
                       'odomNoise to answer message %d (got %d)' % (k, self._count()))
            self.pub.publish(odom(t, v, w))
        end = time.time() + 10.0
        while self._count() < N and time.time() < end:
            time.sleep(0.01)
        with self.lock:
            got = set(m.header.stamp.to_sec() for m in self.outputs)
        missing = [k for k, (t, _, _) in enumerate(inputs)
                   if rospy.Time.from_sec(t).to_sec() not in got]
        self.assertEqual(missing, [], 'outputs missing for %d of %d inputs: %s'
                         % (len(missing), N, missing[:50]))
        elapsed = time.time() - t_start
        time.sleep(0.2)
        with self.lock:
            out = list(self.outputs)
        self.assertEqual(len(out), N, 'outputs: %d for %d inputs' % (len(out), N))
        for (t, _, _), m in zip(inputs, out):
            self.assertEqual(m.header.stamp, rospy.Time.from_sec(t))
        self.assertTrue(all(m.header.frame_id == 'odom_noise' for m in out))
        self.assertTrue(all(m.child_frame_id == 'base_link' for m in out))

        stamps = np.array([m.header.stamp.to_sec() for m in out])
        v_true = np.array([v for _, v, _ in inputs])
        w_true = np.array([w for _, _, w in inputs])
        v_noisy = np.array([m.twist.twist.linear.x for m in out])
        w_noisy = np.array([m.twist.twist.angular.z for m in out])
        ev, ew = v_noisy - v_true, w_noisy - w_true

        # -- the noise ---------------------------------------------------------------
        sv, sw = float(np.std(ev, ddof=1)), float(np.std(ew, ddof=1))
        mv, mw = float(np.mean(ev)), float(np.mean(ew))
        corr = float(np.corrcoef(ev, ew)[0, 1])
        rospy.loginfo('check_odom_noise: %d messages in %.2f s; noise std v %.5f m/s, w %.5f rad/s;'
                      ' mean v %.5f, w %.5f; corr %.4f', N, elapsed, sv, sw, mv, mw, corr)
        self.assertLess(abs(sv - SIGMA_V), STD_TOL, 'std of the v noise %.5f' % sv)
        self.assertLess(abs(sw - SIGMA_W), STD_TOL, 'std of the w noise %.5f' % sw)
        for wrong_v, wrong_w in ((0.08, 0.05),):        # the tolerance is tight enough
            self.assertGreater(abs(sv - wrong_v), STD_TOL)
            self.assertGreater(abs(sw - wrong_w), STD_TOL)
        self.assertLess(abs(mv), 4 * SIGMA_V / math.sqrt(N))
        self.assertLess(abs(mw), 4 * SIGMA_W / math.sqrt(N))
        self.assertLess(abs(corr), 4 / math.sqrt(N))
        # the published twist covariance is the injected noise
        tc = np.array(out[-1].twist.covariance).reshape(6, 6)
        want_tc = np.zeros((6, 6))
        want_tc[0, 0], want_tc[5, 5] = SIGMA_V ** 2, SIGMA_W ** 2
        np.testing.assert_allclose(tc, want_tc, rtol=0, atol=1e-15)

        # -- the pose: an independent integration of the published twists ------------
        pose = np.zeros(3)
        P = np.zeros((3, 3))
        Qn = np.diag([SIGMA_V ** 2, SIGMA_W ** 2])
        worst_xy = worst_yaw = worst_P = 0.0
        traces = []
        for k, m in enumerate(out):
            if k > 0:
                dt = min(stamps[k] - stamps[k - 1], MAX_DT)
                v, w = v_noisy[k], w_noisy[k]
                c, s = math.cos(pose[2]), math.sin(pose[2])
                A = np.array([[1.0, 0.0, -v * s * dt], [0.0, 1.0, v * c * dt], [0.0, 0.0, 1.0]])
                W = np.array([[c * dt, 0.0], [s * dt, 0.0], [0.0, dt]])
                P = A.dot(P).dot(A.T) + W.dot(Qn).dot(W.T)
                pose = np.array([pose[0] + v * c * dt, pose[1] + v * s * dt,
                                 wrap(pose[2] + w * dt)])
            p = m.pose.pose
            self.assertEqual(p.position.z, 0.0)
            worst_xy = max(worst_xy, abs(p.position.x - pose[0]), abs(p.position.y - pose[1]))
            worst_yaw = max(worst_yaw, abs(wrap(yaw_of(p.orientation) - pose[2])))
            C = np.array(m.pose.covariance).reshape(6, 6)
            np.testing.assert_array_equal(C, C.T, 'pose covariance %d not symmetric' % k)
            C3 = C[np.ix_([0, 1, 5], [0, 1, 5])]
            worst_P = max(worst_P,
                          float(np.max(np.abs(C3 - P))) / max(1e-12, float(np.max(np.abs(P)))))
            traces.append(C[0, 0] + C[1, 1] + C[5, 5])
        rospy.loginfo('check_odom_noise: end pose (%.4f, %.4f, %.4f); largest pose error %.2e m, '
                      '%.2e rad; covariance relative error %.2e; final var x %.4g y %.4g yaw %.4g',
                      pose[0], pose[1], pose[2], worst_xy, worst_yaw, worst_P, P[0, 0], P[1, 1],
                      P[2, 2])
        self.assertLess(worst_xy, 1e-9)
        self.assertLess(worst_yaw, 1e-9)
        self.assertLess(worst_P, 1e-9)
        self.assertGreater(float(np.sum(v_true[1:] * np.minimum(np.diff(stamps), MAX_DT))), 10.0,
                           'the test path should be long (m)')
        # covariance: 0 at the start (the frame is defined by the start pose), then growing
        self.assertEqual(traces[0], 0.0)
        # the yaw variance grows at every step; the (x, y) variances only in the long run:
        # they shrink for a while each time the curving path comes back towards where an
        # early heading error pivots it (the propagation above is the reference anyway)
        yaw_var = [np.array(m.pose.covariance)[35] for m in out]
        self.assertTrue(all(b > a for a, b in zip(yaw_var[:-1], yaw_var[1:])),
                        'the yaw variance does not grow at every step')
        self.assertTrue(0 < traces[1] < traces[N // 4] < traces[N // 2] < traces[-1],
                        'the pose covariance does not grow: traces %s'
                        % [traces[i] for i in (1, N // 4, N // 2, -1)])
        C = np.array(out[-1].pose.covariance).reshape(6, 6)
        self.assertTrue(np.all(np.linalg.eigvalsh(C[np.ix_([0, 1, 5], [0, 1, 5])]) > 0))
        # yaw variance: sigma_w^2 dt^2 per step, one capped step of 0.1 s
        n_steps = N - 1
        want_yaw_var = SIGMA_W ** 2 * ((n_steps - 1) * DT ** 2 + MAX_DT ** 2)
        self.assertAlmostEqual(C[5, 5], want_yaw_var, delta=1e-6 * want_yaw_var)  # stamps in ns

        # -- reproducibility with the same seed --------------------------------------
        ref = OdomNoiseInjector(SIGMA_V, SIGMA_W, seed, MAX_DT)
        steps = [ref.step(t, v, w) for t, v, w in inputs]
        self.assertEqual([(s.v, s.w) for s in steps[:5]],
                         [(float(a), float(b)) for a, b in zip(v_noisy[:5], w_noisy[:5])])
        np.testing.assert_array_equal([s.v for s in steps], v_noisy)
        np.testing.assert_array_equal([s.w for s in steps], w_noisy)
        other = OdomNoiseInjector(SIGMA_V, SIGMA_W, seed + 1, MAX_DT)
        self.assertNotEqual(other.step(*inputs[0])[1], v_noisy[0])

        # -- bad inputs: a NaN twist, an out-of-order stamp, then a good one ----------
        n0 = self._count()
        t_last = inputs[-1][0]
        self.pub.publish(odom(t_last + DT, float('nan'), 0.1))
        self.pub.publish(odom(t_last + DT, 0.2, float('inf')))
        self.pub.publish(odom(t_last - 0.5, 0.2, 0.1))          # older, within reset_jump
        self.pub.publish(odom(t_last + 2 * DT, 0.2, 0.1))
        self._wait(lambda: self._count() > n0, 5.0, 'the output of the good message')
        time.sleep(0.3)
        with self.lock:
            late = self.outputs[n0:]
        self.assertEqual([m.header.stamp for m in late], [rospy.Time.from_sec(t_last + 2 * DT)],
                         'only the good message may come out')
        m = late[0]
        vals = [m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x]
        vals += list(m.pose.covariance)
        self.assertTrue(all(math.isfinite(v) for v in vals))
        self.assertTrue(rosnode.rosnode_ping(NODE, max_count=1, verbose=False),
                        '%s does not answer a ping' % NODE)

    def test_refusing_every_message_is_an_error_and_does_not_latch(self):
        statuses = []
        name = NODE[1:] + ': /odom input'

        def on_diag(msg):
            with self.lock:
                statuses.extend((time.time(), s) for s in msg.status if s.name == name)
        sub = rospy.Subscriber('/diagnostics', DiagnosticArray, on_diag, queue_size=100)

        def level_since(t0, level):
            with self.lock:
                return [s for t, s in statuses if t > t0 and s.level == level]
        t0, k = time.time(), 0
        while not level_since(t0, DiagnosticStatus.ERROR) and time.time() - t0 < 10.0:
            self.pub.publish(odom(5000.0 + DT * k, 1e9, 0.0))      # beyond the Kobuki's limits
            k += 1
            time.sleep(0.02)
        errors = level_since(t0, DiagnosticStatus.ERROR)
        self.assertTrue(errors, 'no ERROR on /diagnostics while every message is refused')
        self.assertIn('refusing every message', errors[0].message)
        self.assertIn('implausible', errors[0].message)
        n0, t1 = self._count(), time.time()
        while not level_since(t1 + 1.2, DiagnosticStatus.OK) and time.time() - t1 < 10.0:
            self.pub.publish(odom(5000.0 + DT * k, 0.2, 0.1))
            k += 1
            time.sleep(0.02)
        self.assertTrue(level_since(t1 + 1.2, DiagnosticStatus.OK),
                        'the input status does not return to OK on good data')
        self.assertGreater(self._count() - n0, 20, 'the good messages after it are not used')
        sub.unregister()


if __name__ == '__main__':
    rospy.init_node('check_odom_noise')
    rostest.rosrun('ar_markers_correction', 'check_odom_noise', TestOdomNoiseNode, sys.argv)
