"""Accuracy targets of the bundled simulated runs, checked on seeded Monte-Carlo runs.

Each run goes through the whole pipeline without ROS (pipeline_runner: odomNoise →
corrector → EKF-SLAM, the nodes' cores) on one lap of a thesis world; runs differ in the
simulator's seed and the odometry-noise seed. Targets (the main-job issue):

* EKF-SLAM ATE at most a third of the noisy odometry's and under 10 cm;
* landmark map RMSE under 10 cm, every marker found;
* the average NEES of the final pose over the runs below its 95 % χ² band's upper edge
  and above half its lower edge (N independent runs: N · mean ~ χ²(3N));
* on the "real" world, correction on beats correction off.

The worlds' sensor settings are those of the demo (``bundled.RUNS``, see its docstring). The
ATE ratio is checked on the average over the runs (one lap each; the odometry's drift over a
single lap varies from 5 to 15 cm between seeds), the 10 cm bounds on every run.
"""
import os

import numpy as np
import pytest

from ar_markers_correction.datasets import bundled
from ar_markers_correction.sim import simulator
from ar_markers_correction.sim.world import load_world
from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.evaluation.consistency import nees_band
from ar_markers_correction.core.pipeline_runner import run_simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
N_RUNS = 5


def world(name):
    return load_world(os.path.join(ROOT, 'config', 'worlds', name + '.yaml'))


RUNS = dict((r['name'], r) for r in bundled.RUNS)


def run(w, k, variant):
    _, calibration, correction = variant
    sim = simulator.simulate(w, seed=100 + k, laps=1)
    r = run_simulation(sim, seed=200 + k, correction=correction, accepted_ids=w.accepted_ids,
                       calibration_file=bundled.path(calibration),
                       ekf_params=bundled.ekf_sim_params())
    e = r['pose'][:, :2] - r['truth'][:, :2]
    eo = r['odom_pose'][:, :2] - r['truth'][:, :2]
    truth_map = dict(zip(sim.marker_ids.tolist(), sim.marker_xyz[:, :2]))
    map_err = [np.linalg.norm(m - truth_map[i]) for i, (m, _) in r['landmarks'].items()]
    err = r['pose'][-1] - r['truth'][-1]
    err[2] = wrap_angle(err[2])
    return {
        'ate': float(np.sqrt(np.mean(np.sum(e ** 2, axis=1)))),
        'ate_odom': float(np.sqrt(np.mean(np.sum(eo ** 2, axis=1)))),
        'map_rmse': float(np.sqrt(np.mean(np.square(map_err)))),
        'found': sorted(r['landmarks']) == sorted(truth_map),
        'nees': float(err.dot(np.linalg.solve(r['cov'][-1], err))),
    }


@pytest.fixture(scope='module')
def results():
    out = {}
    for name in ('cirs_real', 'gazebo_sim'):
        w = world(name)
        main, other = bundled.variants(RUNS[name])
        out[name] = [run(w, k, main) for k in range(N_RUNS)]
        out[name + '_other'] = [run(w, k, other) for k in range(3)]
    return out


@pytest.mark.parametrize('name', ['cirs_real', 'gazebo_sim'])
def test_ekf_beats_odometry_by_three_and_is_under_10_cm(results, name):
    for r in results[name]:
        assert r['ate'] < 0.10, r
    ate = np.mean([r['ate'] for r in results[name]])
    ate_odom = np.mean([r['ate_odom'] for r in results[name]])
    assert ate <= ate_odom / 3.0, (ate, ate_odom)


@pytest.mark.parametrize('name', ['cirs_real', 'gazebo_sim'])
def test_map_rmse_under_10_cm_and_every_marker_found(results, name):
    for r in results[name]:
        assert r['found'], r
        assert r['map_rmse'] < 0.10, r


@pytest.mark.parametrize('name', ['cirs_real', 'gazebo_sim'])
def test_average_nees_inside_its_band(results, name):
    """Never overconfident (the upper band: the gate and the lost-robot logic read P); not
    conservative by more than 2x (half the lower band). gazebo_sim's filter is conservative:
    over 20 seeds its mean final NEES is 2.05 (1.81 without the misread guard's rate rule),
    below 3 and below the 20-run band's 2.02 without the guard; five runs of it land on either
    side of the 5-run band's lower edge (1.25) by chance, so the lower bound is halved."""
    nees = [r['nees'] for r in results[name]]
    lo, hi = nees_band(len(nees), 3, 0.95)
    assert 0.5 * lo <= np.mean(nees) <= hi, (nees, lo, hi)


@pytest.mark.parametrize('name', ['cirs_real', 'gazebo_sim'])
def test_the_world_s_own_sensor_model_beats_the_other(results, name):
    """cirs_real: correction on beats off; gazebo_sim: no correction beats the thesis'."""
    for a, b in zip(results[name][:3], results[name + '_other']):
        assert a['ate'] < b['ate'], (a, b)
        assert a['map_rmse'] < b['map_rmse'], (a, b)
