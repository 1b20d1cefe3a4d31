"""The closed-form map fix of core/map_fix.py against ground truth and independent numbers.

* noise-free sightings give the true pose to rounding — from one frame of three landmarks, and
  from two landmarks seen one at a time with the odometry between;
* one landmark, however many frames, gives no fix (the rotation about it is unobservable);
* a misread (the sightings disagree with the map) is refused;
* on seeded noisy windows the fix's covariance is honest (mean NEES inside its 95 % band) and
  its cross-covariance with the map is the finite-difference derivative of the fix times C.
"""
import numpy as np
import pytest

from ar_markers_correction.core.map_fix import MapFixer, WindowFrame
from ar_markers_correction.core.schmidt import ConsideredMap, observation
from ar_markers_correction.core.transforms import se2_compose, se2_inverse
from ar_markers_correction.evaluation.consistency import nees_band
from ar_markers_correction.filters.angles import wrap_angle
from numdiff import numerical_jacobian

MEANS = np.array([[3.0, 1.0], [3.5, -1.0], [1.0, 2.5], [-2.0, 0.5]])
IDS = [16, 17, 18, 19]


def cmap(C=None):
    return ConsideredMap(IDS, MEANS, 1e-6 * np.eye(8) if C is None else C)


def sighting(pose, k, rng=None, sigma=0.0):
    y = observation(pose, MEANS[k])[0]
    if rng is not None:
        y = y + rng.normal(scale=sigma, size=2)
    return (IDS[k], y, max(sigma, 1e-3) ** 2 * np.eye(2))


def window(poses, seen, rng=None, sigma=0.0, inc_sigma=0.0):
    """Frames at ``poses`` seeing landmarks ``seen[i]``; the increments between them exact
    (or with noise ``inc_sigma``)."""
    frames = []
    for i, pose in enumerate(poses):
        inc = np.zeros(3) if i == 0 else se2_compose(se2_inverse(poses[i - 1]), pose)
        if rng is not None and i and inc_sigma:
            inc = inc + rng.normal(scale=inc_sigma, size=3)
        frames.append(WindowFrame(float(i), inc, max(inc_sigma, 1e-4) ** 2 * np.eye(3),
                                  [sighting(pose, k, rng, sigma) for k in seen[i]]))
    return frames


def assert_pose(a, b, tol):
    assert a[:2] == pytest.approx(b[:2], abs=tol)
    assert wrap_angle(a[2] - b[2]) == pytest.approx(0.0, abs=tol)


def test_one_frame_of_three_landmarks_gives_the_true_pose():
    truth = np.array([0.4, -0.2, 0.7])
    fix, reason = MapFixer().fix(window([truth], [[0, 1, 2]]), cmap())
    assert reason == ''
    assert_pose(fix.pose, truth, 1e-9)
    assert fix.ids == [16, 17, 18] and fix.dof == 3


def test_two_landmarks_seen_one_at_a_time_through_the_odometry():
    poses = [np.array([0.0, 0.0, 0.3]), np.array([0.4, 0.1, 0.9]), np.array([0.7, 0.4, 1.6])]
    fix, reason = MapFixer().fix(window(poses, [[0], [0], [2]]), cmap())
    assert reason == ''
    assert_pose(fix.pose, poses[-1], 1e-9)


def test_one_landmark_in_many_frames_gives_no_fix():
    poses = [np.array([0.1 * i, 0.05 * i, 0.2 * i]) for i in range(6)]
    fix, reason = MapFixer().fix(window(poses, [[1]] * 6), cmap())
    assert fix is None and 'rotation' in reason


def test_a_misread_that_disagrees_with_the_map_is_refused():
    truth = np.array([0.4, -0.2, 0.7])
    frames = window([truth], [[0, 1, 2]], np.random.RandomState(0), 0.01)
    mid, y, R = frames[0].sightings[2]
    frames[0].sightings[2] = (mid, y + [0.8, -0.5], R)
    fix, reason = MapFixer().fix(frames, cmap())
    assert fix is None and 'disagree' in reason


def test_landmarks_too_close_for_the_heading_wait():
    truth = np.array([0.0, 0.0, 0.0])
    near = ConsideredMap([1, 2], [[3.0, 0.0], [3.0, 0.02]], 1e-4 * np.eye(4))
    frames = [WindowFrame(0.0, np.zeros(3), 1e-8 * np.eye(3),
                          [(1, observation(truth, [3.0, 0.0])[0], 1e-4 * np.eye(2)),
                           (2, observation(truth, [3.0, 0.02])[0], 1e-4 * np.eye(2))])]
    fix, reason = MapFixer(max_sigma=(0.3, 0.2)).fix(frames, near)
    assert fix is None and 'too close' in reason


def test_fix_covariance_is_honest_on_noisy_windows():
    rng = np.random.RandomState(5)
    A = rng.normal(scale=0.02, size=(8, 8))
    C = A.dot(A.T) + 1e-4 * np.eye(8)
    L = np.linalg.cholesky(C)
    poses = [np.array([0.0, 0.0, 0.2]), np.array([0.3, 0.1, 0.5]), np.array([0.5, 0.3, 0.9])]
    nees = []
    for _ in range(1000):
        m = ConsideredMap(IDS, MEANS + L.dot(rng.normal(size=8)).reshape(4, 2), C)
        fix, _ = MapFixer(gate_probability=1.0 - 1e-9).fix(
            window(poses, [[0, 1], [1], [2, 3]], rng, 0.02, 0.005), m)
        e = fix.pose - poses[-1]
        e[2] = wrap_angle(e[2])
        nees.append(e.dot(np.linalg.solve(fix.cov, e)))
    lo, hi = nees_band(len(nees), 3)
    assert lo <= np.mean(nees) <= hi, np.mean(nees)


def test_cross_covariance_is_the_derivative_of_the_fix_times_the_map_covariance():
    # noise-free sightings: the residual is 0, so the linear formula is exact (with noise it
    # misses the residual's second-order terms, a few per cent)
    rng = np.random.RandomState(4)
    A = rng.normal(scale=0.02, size=(8, 8))
    C = A.dot(A.T) + 1e-4 * np.eye(8)
    poses = [np.array([0.0, 0.0, 0.2]), np.array([0.3, 0.1, 0.5])]
    frames = window(poses, [[0, 1], [2]])
    fix, _ = MapFixer().fix(frames, ConsideredMap(IDS, MEANS, C))

    def pose_of(flat_means):
        return MapFixer().fix(frames, ConsideredMap(IDS, flat_means.reshape(4, 2), C))[0].pose

    D = numerical_jacobian(pose_of, MEANS.reshape(-1), eps=1e-6)
    assert fix.cross == pytest.approx(D.dot(C), abs=1e-7)
    assert fix.cov == pytest.approx(fix.cov.T, abs=0)
