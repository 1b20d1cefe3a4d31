"""Unit tests of ar_markers_correction.sim.simulator (ROS-free; no roscore): the detections of a
simulated run over a lap, its bias, noise and gross errors, seeding, and saving a run."""

import math
import os

import numpy as np
import pytest

from ar_markers_correction.core import calibration_model as calibration
from ar_markers_correction.sim import simulator as sim
from ar_markers_correction.sim.sensor_model import sigma_model
from ar_markers_correction.sim.world import load_world

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORLDS = os.path.join(ROOT, 'config', 'worlds')
CIRS = os.path.join(WORLDS, 'cirs_real.yaml')
GAZEBO = os.path.join(WORLDS, 'gazebo_sim.yaml')

#: Least number of detections of every marker on one lap of each bundled world.
MIN_DETECTIONS_PER_LAP = 40


@pytest.fixture(scope='module')
def cirs():
    return load_world(CIRS)


@pytest.fixture(scope='module')
def gazebo():
    return load_world(GAZEBO)


@pytest.fixture(scope='module')
def cirs_run(cirs):
    return sim.simulate(cirs, seed=7)


@pytest.fixture(scope='module')
def gazebo_run(gazebo):
    return sim.simulate(gazebo, seed=7)


@pytest.mark.parametrize('which', ['cirs', 'gazebo'])
def test_every_marker_is_seen_many_times_per_lap(which, request):
    world = request.getfixturevalue(which)
    run = request.getfixturevalue(which + '_run')
    counts = run.detection_counts()
    assert list(counts) == [m.id for m in world.markers]
    for marker_id, n in counts.items():
        assert n >= MIN_DETECTIONS_PER_LAP, (world.name, marker_id, n)
        stamps = run.det_t[run.det_frame[run.det_id == marker_id]]
        assert stamps.max() - stamps.min() > 2.0          # over more than one glimpse
    # at most one detection per marker per frame, frames in order
    key = run.det_frame * 1000 + run.det_id
    assert len(np.unique(key)) == len(key)
    assert np.all(np.diff(run.det_frame) >= 0)


def test_frames_iterate_every_detection(gazebo_run):
    run = gazebo_run
    frames = list(run.frames())
    assert len(frames) == len(run.det_t)
    np.testing.assert_allclose([f[0] for f in frames], np.arange(len(frames)) / 15.0)
    flat = [d for _, dets in frames for d in dets]
    assert len(flat) == len(run.det_id)
    assert [d[0] for d in flat] == list(run.det_id)
    np.testing.assert_allclose([d[1:] for d in flat], run.det_xyz)


def test_correcting_noiseless_measurements_returns_the_truth(cirs):
    run = sim.simulate(cirs, seed=3, noise=False)
    assert run.meta['bias'] and not run.meta['noise']
    xyz, truth = run.det_xyz, run.det_true_xyz
    x_c = calibration.poly23(calibration.THESIS_POLY_X, xyz[:, 0], xyz[:, 2])
    z_c = calibration.poly23(calibration.THESIS_POLY_Z, xyz[:, 0], xyz[:, 2])
    np.testing.assert_allclose(x_c, truth[:, 0], atol=1e-9, rtol=0)
    np.testing.assert_allclose(z_c, truth[:, 2], atol=1e-9, rtol=0)
    np.testing.assert_array_equal(xyz[:, 1], truth[:, 1])               # y' = y
    assert np.max(np.abs(xyz - truth)) > 0.05                          # the bias is there
    # the corrector's own model (the file the corrector node loads) agrees
    model = calibration.CalibrationModel.from_yaml(os.path.join(ROOT, 'config',
                                                                'calibration_thesis.yaml'))
    corrected = np.column_stack(model.correct(xyz[:, 0], xyz[:, 1], xyz[:, 2]))
    np.testing.assert_allclose(corrected, truth, atol=1e-9, rtol=0)
    # and the simulator's noise model is the corrector's deviation model at the truth
    sigma = np.column_stack(model.deviation(truth[:, 0], truth[:, 2]))
    np.testing.assert_allclose(sigma_model(cirs.noise, truth), sigma, rtol=1e-12)


def test_gazebo_world_is_perfect(gazebo_run):
    np.testing.assert_array_equal(gazebo_run.det_xyz, gazebo_run.det_true_xyz)
    assert not gazebo_run.meta['bias'] and not gazebo_run.meta['noise']


def test_noise_std_matches_the_model(cirs):
    noisy = sim.simulate(cirs, seed=11, laps=3)
    clean = sim.simulate(cirs, seed=11, laps=3, noise=False)
    np.testing.assert_array_equal(noisy.det_true_xyz, clean.det_true_xyz)
    sigma = sigma_model(cirs.noise, noisy.det_true_xyz)
    u = (noisy.det_xyz - clean.det_xyz) / sigma                  # should be N(0, 1) per axis
    n = len(u)
    assert n > 2500
    se = 1.0 / math.sqrt(2 * n)                                  # std error of a std dev
    np.testing.assert_allclose(u.std(axis=0), 1.0, atol=4 * se)  # a 10 % error fails
    np.testing.assert_allclose(u.mean(axis=0), 0.0, atol=4 / math.sqrt(n))
    # and it is the z noise that grows with depth (thesis Figure 9.22)
    dz = (noisy.det_xyz - clean.det_xyz)[:, 2]
    far = noisy.det_true_xyz[:, 2] > 2.0
    near = noisy.det_true_xyz[:, 2] < 1.0
    assert dz[far].std() > 2 * dz[near].std()
    # the x, y, z noises are independent
    c = np.corrcoef(u.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 4 / math.sqrt(n))


def test_noise_flag_turns_noise_on_for_the_gazebo_world(gazebo):
    run = sim.simulate(gazebo, seed=2, noise=True)
    assert run.meta['noise'] and not run.meta['bias']
    d = run.det_xyz - run.det_true_xyz
    assert 0.0 < np.abs(d).max() < 0.2
    u = d / sigma_model(gazebo.noise, run.det_true_xyz)
    assert u.std() == pytest.approx(1.0, abs=0.1)


def test_same_seed_same_run_different_seed_different_run(cirs):
    a = sim.simulate(cirs, seed=5)
    b = sim.simulate(cirs, seed=5)
    c = sim.simulate(cirs, seed=6)
    for name in sim.SimRun._ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.pose, c.pose)               # the trajectory is deterministic
    np.testing.assert_array_equal(a.det_true_xyz, c.det_true_xyz)
    assert not np.array_equal(a.det_xyz, c.det_xyz)
    assert np.all(np.any(a.det_xyz != c.det_xyz, axis=1))


def test_outliers_and_false_detections_are_off_by_default_and_flagged(cirs, cirs_run):
    assert np.all(cirs_run.det_flag == sim.FLAG_TRUE)
    run = sim.simulate(cirs, seed=4, outlier_probability=0.1, false_rate=0.2)
    assert run.meta['outlier_probability'] == 0.1 and run.meta['false_rate'] == 0.2
    false = run.det_flag == sim.FLAG_FALSE
    out = run.det_flag == sim.FLAG_OUTLIER
    n_frames, n_true = len(run.det_t), int(np.sum(~false))
    assert abs(false.sum() - 0.2 * n_frames) < 4 * math.sqrt(0.2 * 0.8 * n_frames)
    assert abs(out.sum() - 0.1 * n_true) < 4 * math.sqrt(0.1 * 0.9 * n_true)
    assert set(run.det_id[false]) == {30} and 30 not in cirs.accepted_ids
    assert np.all(np.diff(run.det_frame) >= 0)
    # false detections are inside the field of view and range
    g = run.det_xyz[false]
    assert np.all(np.abs(np.arctan2(g[:, 0], g[:, 2])) <= math.radians(31.0))
    assert np.all(np.linalg.norm(g, axis=1) <= 4.5 + 0.1)
    # the genuine detections are the same as without them
    base = sim.simulate(cirs, seed=4)
    np.testing.assert_array_equal(run.det_true_xyz[~false], base.det_true_xyz)
    np.testing.assert_array_equal(run.det_xyz[~false & ~out], base.det_xyz[~out[~false]])
    assert sim.simulate(cirs, seed=4).detection_counts() == run.detection_counts()


def test_save_and_load_npz(tmp_path, cirs_run):
    path = str(tmp_path / 'run.npz')
    cirs_run.save(path)
    back = sim.SimRun.load(path)
    for name in sim.SimRun._ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(cirs_run, name))
    assert back.meta == cirs_run.meta
    again = sim.SimRun.from_dict(cirs_run.to_dict())
    np.testing.assert_array_equal(again.det_xyz, cirs_run.det_xyz)
    assert back.meta['world'] == 'cirs_real' and back.meta['seed'] == 7
