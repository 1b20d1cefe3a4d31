"""The sighting noise from a run with a ground truth (calibration/sighting_fit.py, issue 15):
the errors along / across the ray, the correlation factor of correlated errors against its
closed form, the deviation fit recovering the model that made the errors, and the sightings
put against the truth through the camera mount."""
import math

import numpy as np
import pytest

from ar_markers_correction.calibration import sighting_fit
from ar_markers_correction.core.calibration_model import CalibrationModel, poly2
from ar_markers_correction.core.pipeline_runner import mount_transform
from ar_markers_correction.core.transforms import rpy_matrix


def test_ray_errors_project_on_the_ray_and_its_perpendicular():
    along, across = sighting_fit.ray_errors([[0.0, 2.0]], [[0.1, 1.8]])
    assert along[0] == pytest.approx(0.2) and across[0] == pytest.approx(-0.1)
    rng = np.random.RandomState(3)
    m = rng.uniform(-3, 3, (50, 2)) + [0.0, 4.0]
    d = rng.normal(0, 0.1, (50, 2))
    along, across = sighting_fit.ray_errors(m, m - d)
    assert np.allclose(along ** 2 + across ** 2, (d ** 2).sum(axis=1))
    u = m / np.linalg.norm(m, axis=1)[:, None]
    assert np.allclose(along, (d * u).sum(axis=1))


def _ar1_tracks(n_tracks, n, phi, rate, rng):
    """Unit-variance AR(1) errors at ``rate`` Hz in tracks (one group each)."""
    t, g, e = [], [], []
    for k in range(n_tracks):
        x = np.empty(n)
        x[0] = rng.normal()
        for i in range(1, n):
            x[i] = phi * x[i - 1] + math.sqrt(1 - phi * phi) * rng.normal()
        t.append(np.arange(n) / rate)
        g.append(np.full(n, k))
        e.append(x)
    return np.concatenate(t), np.concatenate(g), np.concatenate(e)


def test_the_correlation_factor_of_ar1_errors_is_the_closed_form():
    rng = np.random.RandomState(7)
    phi, rate, n = 0.8, 10.0, 200
    t, g, e = _ar1_tracks(150, n, phi, rate, rng)
    kappa, lag = sighting_fit.correlation_factor(t, g, e)
    # rho(k) = phi^k falls below 0.05 in the bin [1.6, 3.2) s (phi^16 = 0.028; the bin
    # [0.8, 1.6) still averages ~0.09): the sum runs over lags 1..15 samples
    assert lag == pytest.approx(1.6)
    expected = 1.0 + 2.0 * sum((1.0 - k / float(n)) * phi ** k for k in range(1, 16))
    assert kappa == pytest.approx(expected, rel=0.08)
    assert 1.0 + 2.0 * phi / (1 - phi) > kappa > 6.0          # and far from independent


def test_independent_errors_have_no_inflation():
    rng = np.random.RandomState(8)
    t, g, e = _ar1_tracks(100, 100, 0.0, 10.0, rng)
    kappa, lag = sighting_fit.correlation_factor(t, g, e)
    assert kappa == pytest.approx(1.0, abs=0.1) and lag <= 0.2


def test_pairs_of_different_groups_do_not_count():
    rng = np.random.RandomState(9)
    e = rng.normal(size=400)
    t = np.tile(np.arange(200) / 10.0, 2)
    same = np.concatenate([e[:200], e[:200]])           # two groups, identical errors
    k_apart, _ = sighting_fit.correlation_factor(t, np.repeat([0, 1], 200), same)
    k_together, _ = sighting_fit.correlation_factor(t, np.zeros(400), same)
    assert k_apart == pytest.approx(1.0, abs=0.15) and k_together > 1.5


@pytest.mark.parametrize('phi', [0.0, 0.7])
def test_the_fit_recovers_the_deviation_model_and_its_inflation(phi):
    rng = np.random.RandomState(11)
    n_tracks, n = 200, 120
    t, g, unit = _ar1_tracks(n_tracks, n, phi, 10.0, rng)
    _, _, unit_x = _ar1_tracks(n_tracks, n, 0.0, 10.0, rng)
    z = rng.uniform(0.5, 6.0, t.size)
    x = rng.uniform(-2.5, 2.5, t.size)
    true_z, true_x = [0.004, 0.02, 0.03], [0.0, 0.01, 0.02]
    along = unit * poly2(true_z, z)
    across = unit_x * poly2(true_x, np.abs(x))
    fit = sighting_fit.fit_sighting_noise(x, z, along, across, t, g)
    kappa = 1.0 + 2.0 * sum((1.0 - k / float(n)) * phi ** k for k in range(1, 13))
    for axis, v, true in (('along', np.linspace(1, 5.5, 5), true_z),
                          ('across', np.linspace(0.2, 2.3, 5), true_x)):
        f = fit[axis]
        assert np.allclose(poly2(f['shape'], v), poly2(true, v), rtol=0.06)
        assert f['scale2'] == pytest.approx(1.0, abs=0.06)
    assert fit['across']['kappa'] == pytest.approx(1.0, abs=0.1)
    assert fit['along']['kappa'] == pytest.approx(kappa, rel=0.1)
    v = np.linspace(1, 5.5, 5)
    assert np.allclose(poly2(fit['polyZ_dev'], v), fit['along']['factor'] * poly2(
        fit['along']['shape'], v)) and fit['along']['factor'] == pytest.approx(
            math.sqrt(fit['along']['scale2'] * fit['along']['kappa']))


def test_sightings_against_truth_go_through_the_mount_and_skip_truth_gaps():
    mount_args = {'cam_x': 0.1, 'cam_y': 0.05, 'cam_z': 0.2, 'cam_yaw': -math.pi / 2 + 0.1,
                  'cam_pitch': 0.0, 'cam_roll': -math.pi / 2}
    mount = mount_transform(mount_args)
    truth = {'t': np.array([0.0, 0.1, 0.2, 1.0, 1.1]),
             'pose': np.array([[1.0, 2.0, 0.5], [1.1, 2.0, 0.6], [1.2, 2.0, 0.7],
                               [1.3, 2.0, 0.8], [1.4, 2.0, 0.9]]),
             'landmarks': {7: (4.0, 3.5), 8: (3.0, 0.5)}}
    frames = [(0.05, [(7, 0.3, 0.0, 2.9), (9, 0.0, 0.0, 1.0)]),     # 9: not in the map
              (0.15, [(8, -0.2, 0.0, 2.0)]), (0.6, [(7, 0.1, 0.0, 2.0)])]   # 0.6: truth gap
    sg = sighting_fit.sightings_against_truth(frames, truth, CalibrationModel.identity(),
                                              mount, None, None, max_gap=0.2)
    assert sg['id'].tolist() == [7, 8] and sg['t'].tolist() == [0.05, 0.15]
    # independently: world -> base (pose interpolated) -> camera with homogeneous matrices
    R = rpy_matrix(mount_args['cam_roll'], mount_args['cam_pitch'], mount_args['cam_yaw'])
    T_bc = np.eye(4)
    T_bc[:3, :3], T_bc[:3, 3] = R, [0.1, 0.05, 0.2]
    for k, (tk, lid) in enumerate(((0.05, 7), (0.15, 8))):
        p = truth['pose'][0] + (truth['pose'][1] - truth['pose'][0]) * (tk / 0.1) if \
            tk < 0.1 else truth['pose'][1] + (truth['pose'][2] - truth['pose'][1]) * (
                (tk - 0.1) / 0.1)
        T_wb = np.eye(4)
        c, s = math.cos(p[2]), math.sin(p[2])
        T_wb[:2, :2], T_wb[:2, 3] = [[c, -s], [s, c]], p[:2]
        lm = np.array(list(truth['landmarks'][lid]) + [0.2, 1.0])    # at the camera's height
        cam = np.linalg.inv(T_wb.dot(T_bc)).dot(lm)
        assert sg['x_true'][k] == pytest.approx(cam[0], abs=1e-12)
        assert sg['z_true'][k] == pytest.approx(cam[2], abs=1e-12)
    only8 = sighting_fit.sightings_against_truth(frames, truth, CalibrationModel.identity(),
                                                 mount, [8], 2.5, max_gap=0.2)
    assert only8['id'].tolist() == [8]
    near = sighting_fit.sightings_against_truth(frames, truth, CalibrationModel.identity(),
                                                mount, None, 2.5, max_gap=0.2)
    assert near['id'].tolist() == [8]                    # 7's corrected z' 2.9 > 2.5
