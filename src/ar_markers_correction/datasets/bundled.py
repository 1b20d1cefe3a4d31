"""The bundled default runs of ``make demo`` (and of the tests that hold them to targets).

Each run is one of the thesis' two worlds, simulated with a fixed seed, replayed through the
whole system with a fixed odometry-noise seed. The sensor settings follow the world:

* ``cirs_real`` carries the camera bias the thesis measured, so the corrector runs with the
  thesis' calibration (bias surfaces on); "correction off" is the comparison;
* ``gazebo_sim`` has no camera bias (the thesis' Gazebo), so its sensor model is
  ``config/calibration_gazebo.yaml`` (identity surfaces, pixel-level σ); the comparison runs
  the thesis' surfaces on it, which then ADD a bias.

Both use ``config/ekf_sim.yaml`` (σ floor 0.005 m: the simulated camera has no calibration
residual; the robot default in ``config/ekf.yaml`` is 0.02 m).
"""
import os

from ar_markers_correction.paths import SOURCE_ROOT

ROOT = SOURCE_ROOT

RUNS = [
    {'name': 'cirs_real', 'world': 'config/worlds/cirs_real.yaml', 'seed': 1, 'laps': 2,
     'noise_seed': 11, 'calibration_file': 'config/calibration_thesis.yaml',
     'compare_calibration_file': 'config/calibration_thesis.yaml', 'correction': True},
    {'name': 'gazebo_sim', 'world': 'config/worlds/gazebo_sim.yaml', 'seed': 2, 'laps': 2,
     'noise_seed': 12, 'calibration_file': 'config/calibration_gazebo.yaml',
     'compare_calibration_file': 'config/calibration_thesis.yaml', 'correction': True},
]
EKF_SIM_PARAMS = 'config/ekf_sim.yaml'


def path(rel):
    """Absolute path of a file of the package."""
    return os.path.join(ROOT, rel)


def variants(run):
    """``[(label, calibration_file, correction)]``: the run's own setting, then the comparison.

    For the biased world the comparison is the same calibration with the correction off; for
    the unbiased one it is the thesis' correction applied where there is no bias.
    """
    own = ('main', run['calibration_file'], run['correction'])
    if run['compare_calibration_file'] == run['calibration_file']:
        other = ('correction off', run['calibration_file'], False)
    else:
        other = ('thesis correction', run['compare_calibration_file'], True)
    return [own, other]


def ekf_sim_params():
    """The overrides of config/ekf_sim.yaml as a dict."""
    import yaml
    with open(path(EKF_SIM_PARAMS)) as f:
        return yaml.safe_load(f) or {}


def world_settings(world_path):
    """What a tool given the world file ``world_path`` runs with: ``{'accepted_ids': [...],
    'calibration_file': path or '', 'ekf_params': dict}`` from the world's ``accepted_ids``
    and its ``corrector`` section (paths relative to the world file; absent: '' and {})."""
    import yaml
    from ar_markers_correction.sim.world import load_world
    world = load_world(world_path)
    with open(world_path) as f:
        section = (yaml.safe_load(f) or {}).get('corrector') or {}
    base = os.path.dirname(os.path.abspath(world_path))
    out = {'accepted_ids': list(world.accepted_ids), 'calibration_file': '', 'ekf_params': {}}
    if section.get('calibration_file'):
        out['calibration_file'] = os.path.join(base, section['calibration_file'])
    if section.get('ekf_params'):
        with open(os.path.join(base, section['ekf_params'])) as f:
            out['ekf_params'] = yaml.safe_load(f) or {}
    return out
