"""Unit tests of ar_markers_correction.sim.world (ROS-free; no roscore): the bundled worlds' values
and the validation of world files (every error names the file and the key)."""

import copy
import math
import os

import numpy as np
import pytest
import yaml

from ar_markers_correction.core import calibration_model as calibration
from ar_markers_correction.sim import simulator as sim
from ar_markers_correction.sim.world import WorldError, load_world, world_from_dict

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORLDS = os.path.join(ROOT, 'config', 'worlds')
CIRS = os.path.join(WORLDS, 'cirs_real.yaml')
GAZEBO = os.path.join(WORLDS, 'gazebo_sim.yaml')


@pytest.fixture(scope='module')
def cirs():
    return load_world(CIRS)


@pytest.fixture(scope='module')
def gazebo():
    return load_world(GAZEBO)


def raw(path=CIRS):
    with open(path) as f:
        return yaml.safe_load(f)


def test_load_world_values(cirs):
    assert cirs.name == 'cirs_real'
    assert cirs.odom_rate == 50.0 and cirs.detection_rate == 15.0
    assert cirs.camera.fov_horizontal == pytest.approx(math.radians(62.0))
    assert cirs.camera.max_range == 4.5
    np.testing.assert_allclose(cirs.camera.mount_xyz, [0.10, 0.0, 0.20])
    assert cirs.marker(20).facing == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(cirs.marker(19).normal, [-1.0, 0.0, 0.0], atol=1e-15)
    assert cirs.waypoints.shape[1] == 2
    # every boundary-wall marker looks along the wall's inward normal
    inward = {'south': 90.0, 'east': 180.0, 'north': -90.0, 'west': 0.0}
    for m in cirs.markers:
        if m.wall in inward:
            assert math.degrees(m.facing) == pytest.approx(inward[m.wall])


def test_accepted_ids_cover_the_markers(cirs, gazebo):
    assert cirs.accepted_ids == [16, 17, 18, 19, 20, 21, 22, 23]
    for world in (cirs, gazebo):
        assert set(world.marker_ids) <= set(world.accepted_ids)
    assert {24, 25} <= set(gazebo.accepted_ids)
    assert sorted(cirs.marker_ids) == [17, 18, 19, 20, 21, 22]
    assert sorted(gazebo.marker_ids) == [20, 21, 22, 23, 24, 25]
    # SPEC positions (cm) stored in metres
    assert (cirs.marker(19).x, cirs.marker(19).y) == (2.76, 0.76)
    assert (gazebo.marker(25).x, gazebo.marker(25).y) == (2.89, 2.70)


def test_worlds_use_the_thesis_correction(cirs, gazebo):
    for world in (cirs, gazebo):
        np.testing.assert_array_equal(world.noise.poly_x, calibration.THESIS_POLY_X)
        np.testing.assert_array_equal(world.noise.poly_z, calibration.THESIS_POLY_Z)
    assert cirs.noise.bias and cirs.noise.noise
    assert not gazebo.noise.bias and not gazebo.noise.noise


@pytest.mark.parametrize('edit, message', [
    (lambda d: d.pop('markers'), "missing key 'markers'"),
    (lambda d: d['markers'][1].pop('facing_deg'), "markers[1]: missing key 'facing_deg'"),
    (lambda d: d['markers'][0].update(x='far'), 'markers[0].x: expected a number'),
    (lambda d: d['markers'][2].update(id=20), 'duplicate marker ids'),
    (lambda d: d.update(accepted_ids=[16, 17]), 'does not cover marker ids'),
    (lambda d: d['route'].update(waypoints=[[0, 0], [1, 1]]), 'at least 3'),
    (lambda d: d['route']['waypoints'].insert(1, d['route']['waypoints'][0]), 'zero length'),
    (lambda d: d['robot'].update(speed_mps=0.0), 'speed_mps: expected a positive value'),
    (lambda d: d['camera'].update(fov_horizontal_deg=200.0), 'fov_horizontal_deg'),
    (lambda d: d['camera'].update(max_viewing_angle_deg=95.0), 'max_viewing_angle_deg'),
    (lambda d: d['noise'].update(enabled='yes'), 'noise.enabled: expected true or false'),
    (lambda d: d['noise'].update(outlier_probability=2.0), 'expected a probability'),
    (lambda d: d['noise']['bias'].update(calibration_file='nowhere.yaml'), 'cannot load'),
    (lambda d: d['noise']['bias'].update(poly_x=[1.0]), 'give either calibration_file'),
    (lambda d: d['rates'].pop('odom_hz'), "rates: missing key 'odom_hz'"),
])
def test_world_validation_errors_name_the_key(edit, message):
    d = copy.deepcopy(raw())
    edit(d)
    with pytest.raises(WorldError) as e:
        world_from_dict(d, source='test.yaml', base_dir=WORLDS)
    assert message in str(e.value)
    assert 'test.yaml' in str(e.value)


def test_inline_bias_polynomials_and_defaults():
    d = copy.deepcopy(raw())
    del d['noise']['bias']['calibration_file']
    w = world_from_dict(d)                                      # the thesis' by default
    np.testing.assert_array_equal(w.noise.poly_x, calibration.THESIS_POLY_X)
    d['noise']['bias'].update(poly_x=[0, 1, 0, 0, 0, 0, 0, 0, 0],
                              poly_z=[0, 0, 1, 0, 0, 0, 0, 0, 0])
    w = world_from_dict(d)
    run = sim.simulate(w, seed=0, duration=20.0, noise=False)       # identity: no bias
    np.testing.assert_allclose(run.det_xyz, run.det_true_xyz, atol=1e-12)


def test_load_world_file_errors(tmp_path):
    with pytest.raises(WorldError) as e:
        load_world(str(tmp_path / 'missing.yaml'))
    assert 'missing.yaml' in str(e.value)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(u'markers: [1, 2\n')
    with pytest.raises(WorldError) as e:
        load_world(str(bad))
    assert 'bad.yaml' in str(e.value) and 'YAML' in str(e.value)
    bad.write_text(u'- 1\n- 2\n')
    with pytest.raises(WorldError):
        load_world(str(bad))
