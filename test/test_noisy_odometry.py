"""odom_noise.NoisyOdometry: the odomNoise node's input rules, without ROS."""
import math

import numpy as np

from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.core.odom_noise import NoisyOdometry, OdomNoiseInjector


def test_starts_at_the_first_pose_and_rotates_the_covariance():
    start = (1.0, 2.0, math.pi / 2)
    noisy = NoisyOdometry(seed=4, start_at_first_odom=True)
    ref = OdomNoiseInjector(seed=4)          # same seed: the same noise draws
    for k in range(200):
        status, step, pose, cov = noisy.process(0.02 * k, 0.3, 0.1, start)
        r = ref.step(0.02 * k, 0.3, 0.1)
        assert status is Status.OK
    # origin ⊕ integrated, computed here independently: a 90° turn maps (x, y) to (-y, x)
    assert np.allclose(pose[:2], [1.0 - r.y, 2.0 + r.x], atol=1e-12)
    assert math.isclose(pose[2], math.atan2(math.sin(math.pi / 2 + r.yaw),
                                            math.cos(math.pi / 2 + r.yaw)), abs_tol=1e-12)
    P = r.covariance
    assert np.allclose(cov[0, 0], P[1, 1]) and np.allclose(cov[1, 1], P[0, 0])
    assert np.allclose(cov[0, 1], -P[1, 0]) and np.allclose(cov[2, 2], P[2, 2])


def test_origin_when_start_at_first_odom_is_off():
    noisy = NoisyOdometry(seed=1, start_at_first_odom=False)
    _, _, pose, _ = noisy.process(0.0, 0.0, 0.0, (5.0, 5.0, 1.0))
    assert np.allclose(pose, 0.0)


def test_out_of_order_is_stale_and_a_big_jump_restarts():
    noisy = NoisyOdometry(seed=2, reset_jump=1.0)
    assert noisy.process(10.0, 0.1, 0.0, (0, 0, 0))[0] is Status.OK
    assert noisy.process(10.02, 0.1, 0.0, (0, 0, 0))[0] is Status.OK
    assert noisy.process(10.01, 0.1, 0.0, (0, 0, 0))[0] is Status.STALE
    assert noisy.process(10.04, float('nan'), 0.0, (0, 0, 0))[0] is Status.NON_FINITE
    status, step, pose, _ = noisy.process(2.0, 0.1, 0.0, (3.0, 4.0, 0.0))
    assert status is Status.RESET and step.dt == 0.0
    assert np.allclose(pose, [3.0, 4.0, 0.0])   # restarted at the new message's pose
