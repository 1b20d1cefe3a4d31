"""The calibration workflow takes a detector's range bias out (docs/realsense.md §5, §6).

A marker is rendered (vision.render, 640x360, pixel noise) at known positions in the camera's
optical frame; the OpenCV detector runs with a camera matrix whose focal lengths are 1.2 %
too small, which makes every range 1.2 % short, as aruco_ros' were on these tags. The readings
go through what ``measure_marker`` does (calibration.measurement.MarkerCollector, one
measurement file per position) and ``fit_calibration`` (its main, on the directory, with
``--mirror`` as the thesis measured the right half). On other positions, not in the fit, the
corrected range error is below 1/2.5 of the uncorrected one (measured: 1/3), its mean (the
bias) is gone, and
what is left is the detector's own error: that of the same detector with the true camera
matrix, ±1-2 cm at 640x360 that no smooth surface can take out."""
import math

import numpy as np
import pytest

from ar_markers_correction.calibration.measurement import MarkerCollector
from ar_markers_correction.calibration.measurement_files import measurement_name
from ar_markers_correction.core.calibration_model import CalibrationModel
from ar_markers_correction.sim.world import CameraModel, Marker
from ar_markers_correction.tools.fit_calibration import main as fit_calibration
from ar_markers_correction.vision.aruco_detection import ArucoMarkerDetector
from ar_markers_correction.vision.render import MarkerRenderer, PinholeCamera

RANGE_SCALE = 0.988             # the detector's ranges, 1.2 % short
FRAMES = 6                      # readings per position
JITTER = 0.02                   # m, each reading's marker moved by up to this (known), x and z
#: (x, z) of the fit (right half, mirrored by fit_calibration) and of the check, m
FIT_POINTS = [(f * z, z) for z in (1.0, 1.5, 2.0, 2.5, 3.0) for f in (0.0, 0.2, 0.4)]
CHECK_POINTS = [(s * f * z, z) for z in (1.25, 1.75, 2.25, 2.75) for f in (0.1, 0.3)
                for s in (1, -1)]


def readings(x, z, seed, range_scale=RANGE_SCALE):
    """FRAMES detections (x, y, z) of marker 16 at (x, 0, z) in the optical frame of a camera
    mounted as the robot's, facing it, by a detector whose focal lengths are ``range_scale``
    times the true ones. Each frame moves the marker by a known offset of up to JITTER in x
    and z and takes it off the reading (the rendered corners then fall on other pixels)."""
    rng = np.random.default_rng(seed)
    mount = CameraModel()
    cam = PinholeCamera.spec(0.5)                        # 640x360
    mx, my, mz = mount.mount_xyz
    K = cam.K
    K[0, 0] *= range_scale
    K[1, 1] *= range_scale
    detector = ArucoMarkerDetector(K=K, D=cam.D)
    out = []
    for _ in range(3 * FRAMES):      # OpenCV 4.2's detector misses an odd frame far away
        dx, dz = rng.uniform(-JITTER, JITTER, 2)
        # optical z = base x, optical x = -base y
        marker = Marker(16, mx + z + dz, my - x - dx, mz, math.pi)
        renderer = MarkerRenderer([marker], mount=mount, camera=cam, noise_sigma=2.0,
                                  seed=int(rng.integers(1 << 30)))
        res = detector.detect(renderer.render((0.0, 0.0, 0.0)))
        ids = list(res.ids)
        if 16 in ids:
            out.append(res.tvecs[ids.index(16)] - [dx, 0.0, dz])
        if len(out) == FRAMES:
            break
    assert len(out) == FRAMES, (x, z, len(out))
    return np.array(out)


@pytest.fixture(scope='module')
def fitted(tmp_path_factory):
    d = tmp_path_factory.mktemp('calib')
    for k, (x, z) in enumerate(FIT_POINTS):
        c = MarkerCollector(16, count=FRAMES)
        for r in readings(x, z, seed=k):
            c.add(16, *r)
        c.write(str(d / (measurement_name(x, z) + '.csv')), x, z)
    out = str(d / 'calibration.yaml')
    assert fit_calibration([str(d), '--mirror', '--out', out]) == 0
    return CalibrationModel.from_yaml(out)


@pytest.fixture(scope='module')
def check():
    """Range errors (m) on CHECK_POINTS: [(biased reading, unbiased reading)], means of
    FRAMES; the same seeds for both detectors."""
    out = []
    for k, (x, z) in enumerate(CHECK_POINTS):
        out.append((readings(x, z, 100 + k).mean(axis=0) - [x, 0.0, z],
                    readings(x, z, 100 + k, 1.0).mean(axis=0) - [x, 0.0, z]))
    return out


def _rms(v):
    return float(np.sqrt(np.mean(np.square(v))))


def test_the_injected_bias_is_the_stated_one(check):
    # the true-K detector: mean range error < 0.3 % of 2 m; the scaled one 1.2 % short
    z = np.array([p[1] for p in CHECK_POINTS])
    biased = np.array([b[2] for b, _ in check])
    unbiased = np.array([u[2] for _, u in check])
    assert abs(np.mean(unbiased)) < 0.006
    assert np.mean(biased - unbiased) == pytest.approx(np.mean(z) * (RANGE_SCALE - 1), rel=0.05)


def test_fit_removes_the_range_bias_on_positions_outside_the_fit(fitted, check):
    raw, corrected, own = [], [], []
    for (x, z), (b, u) in zip(CHECK_POINTS, check):
        xc, _, zc = fitted.correct(x + b[0], b[1], z + b[2])
        raw.append(b[2])
        corrected.append((float(xc) - x, float(zc) - z))
        own.append(u[2])
    corrected = np.array(corrected)
    rms_raw, rms_cor, rms_own = _rms(raw), _rms(corrected[:, 1]), _rms(own)
    assert rms_raw > 0.02 and np.mean(raw) < -0.018         # 1.2 % of 1.25 .. 2.75 m, short
    # measured: raw 30.3 mm RMS (mean -27.3 mm), corrected 10.1 mm (mean -4.9 mm), the true-K
    # detector's own 10.1 mm (mean -3.3 mm)
    assert rms_cor < rms_raw / 2.5, (rms_raw, rms_cor)
    assert abs(np.mean(corrected[:, 1]) - np.mean(own)) < 0.003     # the bias is gone
    assert rms_cor < 1.3 * rms_own, (rms_cor, rms_own)      # the detector's own error is left
    # and x stays as good as the detector's own
    assert _rms(corrected[:, 0]) < 0.01
