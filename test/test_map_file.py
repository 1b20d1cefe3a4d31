"""map_file (the saved landmark map) and EkfSlamPipeline.set_prior_map (starting on it)."""
import math

import numpy as np
import pytest
import yaml

from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.core.map_file import MapFileError, load_map, load_saved_map, save_map
from test_ekf_pipeline import LANDMARKS, run_pipeline, start_params, synthetic_run


def test_round_trip(tmp_path):
    entries = {16: (np.array([1.0, 2.0]), np.array([[0.01, 0.002], [0.002, 0.02]]), 7),
               21: (np.array([-0.5, 3.25]), np.eye(2) * 1e-4, 1)}
    path = str(tmp_path / 'sub' / 'map.yaml')
    save_map(path, entries, stamp=12.5)
    back, frame = load_map(path)
    assert frame == 'map' and sorted(back) == [16, 21]
    for mid, (m, c, n) in entries.items():
        assert np.array_equal(back[mid][0], m) and np.array_equal(back[mid][1], c)
        assert back[mid][2] == n
    assert [p.name for p in (tmp_path / 'sub').iterdir()] == ['map.yaml']   # no temp left


@pytest.mark.parametrize('text, what', [
    ('landmarks: [{id: 1, x: 0, y: 0}]', 'covariance'),
    ('landmarks: [{id: 1, x: 0, y: .nan, covariance: [1, 0, 0, 1]}]', 'non-finite'),
    ('landmarks: [{id: 1, x: 0, y: 0, covariance: [1, 2, 2, 1]}]', 'positive definite'),
    ('landmarks: [{id: 1, x: 0, y: 0, covariance: [1, 0, 0, 1]},'
     ' {id: 1, x: 1, y: 0, covariance: [1, 0, 0, 1]}]', 'twice'),
    ('landmarks: [', 'cannot read'),
])
def test_bad_files_are_clear_errors(tmp_path, text, what):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(MapFileError, match=what):
        load_map(str(path))


def test_a_restart_on_the_saved_map_relocalises_and_adds_nothing(tmp_path):
    t, truth, twists, frames = synthetic_run(seed=11, duration=40.0)
    first = EkfSlamPipeline(start_params(truth))
    run_pipeline(first, t, twists, frames)
    path = str(tmp_path / 'map.yaml')
    save_map(path, first.map_entries())
    saved, _ = load_map(path)

    # the node restarts later, somewhere else, with a wrong idea of where it is
    t2, truth2, twists2, frames2 = synthetic_run(seed=12, duration=30.0)
    wrong = truth2[0] + [0.2, -0.15, 0.1]
    second = EkfSlamPipeline({'initial_pose': [float(v) for v in wrong]})
    second.set_prior_map(saved)
    assert sorted(second.landmarks()) == sorted(LANDMARKS)
    est = run_pipeline(second, t2, twists2, frames2)
    assert second.counters()['landmarks_added'] == 0
    assert second.counters()['updates'] > 100
    err = np.linalg.norm(est[-1, :2] - truth2[-1, :2])
    dyaw = abs(math.atan2(math.sin(est[-1, 2] - truth2[-1, 2]),
                          math.cos(est[-1, 2] - truth2[-1, 2])))
    assert err < 0.08 and dyaw < 0.05, (err, dyaw)
    # the map did not move away from where it was
    for mid, (m, _) in second.landmarks().items():
        assert np.linalg.norm(m - saved[mid][0]) < 0.05, mid
    # and a reset (bag restarted) starts again from the saved map, not from nothing
    second.reset()
    assert sorted(second.landmarks()) == sorted(LANDMARKS)


# -- any file content: a MapFileError or a valid map, never anything else ---------------------
def _random_value(rng, depth=0):
    """A random YAML-able value: scalars, lists and mappings, some shaped like landmarks."""
    kind = rng.integers(0, 9 if depth < 4 else 5)
    scalars = [None, True, 0, -1, 2 ** 40, 1e308, float('nan'), 'x', '', 16, 0.5]
    if kind < 5:
        return scalars[rng.integers(len(scalars))]
    if kind == 5:
        return [_random_value(rng, depth + 1) for _ in range(rng.integers(0, 4))]
    if kind == 6:
        return dict(('k%d' % k, _random_value(rng, depth + 1)) for k in range(rng.integers(3)))
    if kind == 7:   # a landmark with some fields wrong
        e = {'id': 16, 'x': 1.0, 'y': 2.0, 'covariance': [1.0, 0.0, 0.0, 1.0]}
        for key in list(e):
            if rng.random() < 0.3:
                e[key] = _random_value(rng, depth + 1)
        return e
    return {'landmarks': [_random_value(rng, depth + 1) for _ in range(rng.integers(0, 3))],
            'stamp': _random_value(rng, depth + 1), 'frame_id': _random_value(rng, depth + 1)}


def _contents(rng):
    """Seeded file contents (bytes) of every kind the issue names, then random documents."""
    import yaml
    yield b'- 1\n- 2\n'                                   # a top-level list
    yield b'42\n'                                         # a scalar
    yield b'\xff\xfe\x00\x01garbage\x80'                  # not UTF-8
    yield bytes(rng.integers(0, 256, 4096, dtype=np.uint8))   # binary
    yield b'[' * 100000 + b']' * 100000                   # deep nesting
    yield b'a: ' + b'{b: ' * 5000 + b'1' + b'}' * 5000
    yield b'landmarks: !!python/object:os.system {}\n'    # no code runs
    yield (b'a: &a [x, x]\nb: &b [*a, *a, *a, *a]\nc: &c [*b, *b, *b, *b]\n'
           b'landmarks: [*c, *c]\n')                      # aliases (billion laughs)
    yield b'landmarks: {id: 1}\n'
    yield b'landmarks: [[1, 2]]\n'
    yield b'landmarks: [{id: 99999999999, x: 0, y: 0, covariance: [1, 0, 0, 1]}]\n'
    yield b'stamp: true\n'
    yield b''
    for _ in range(300):
        yield yaml.safe_dump(_random_value(rng)).encode('utf-8')


def test_any_file_content_is_a_clear_error_or_a_map(tmp_path):
    from ar_markers_correction.core import map_file
    rng = np.random.default_rng(20261215)
    path = str(tmp_path / 'map.yaml')
    errors = loaded = 0
    for k, data in enumerate(_contents(rng)):
        with open(path, 'wb') as f:
            f.write(data)
        try:
            entries, frame = map_file.load_map(path)
        except MapFileError as err:
            assert path in str(err), err
            errors += 1
            continue
        loaded += 1
        assert isinstance(frame, str)
        pipe = EkfSlamPipeline()
        pipe.set_prior_map(entries)          # a loaded map is one the filter can start on
        assert pipe.landmark_count() == len(entries)
    assert errors > 100 and loaded > 10, (errors, loaded)


def test_a_huge_file_is_refused_without_reading_it_all(tmp_path, monkeypatch):
    from ar_markers_correction.core import map_file
    monkeypatch.setattr(map_file, 'MAX_MAP_BYTES', 1000)
    path = tmp_path / 'big.yaml'
    path.write_text('landmarks: []\n' + '# padding\n' * 200)
    with pytest.raises(MapFileError, match='larger than 1000 bytes'):
        load_map(str(path))
    with pytest.raises(MapFileError, match='cannot read'):
        load_map(str(tmp_path))                    # a folder


# -- the joint covariance ------------------------------------------------------------------
def _correlated(seed=0, n=3):
    """``(entries, joint)`` of ``n`` landmarks with a random, strongly correlated joint
    covariance (a common offset: what a SLAM map's landmarks share with the start pose)."""
    rng = np.random.RandomState(seed)
    A = rng.standard_normal((2 * n, 2 * n)) * 0.05
    common = np.tile(np.eye(2), (n, 1))
    joint = A.dot(A.T) + 0.04 * common.dot(common.T)
    entries = dict((16 + k, (rng.uniform(-3, 3, 2), joint[2 * k:2 * k + 2, 2 * k:2 * k + 2].copy(),
                             k + 1)) for k in range(n))
    return entries, joint


def test_the_joint_covariance_round_trips_exactly(tmp_path):
    entries, joint = _correlated()
    path = str(tmp_path / 'map.yaml')
    save_map(path, entries, stamp=3.25, frame_id='room', joint=joint)
    saved = load_saved_map(path)
    assert list(saved.entries) == list(entries)      # the order the joint refers to
    np.testing.assert_array_equal(saved.joint, joint)
    assert saved.frame_id == 'room' and saved.stamp == 3.25
    # the off-diagonal blocks are not zero: correlations were kept, not just the marginals
    assert np.min(np.abs(saved.joint[0:2, 2:4])) > 1e-3
    assert load_map(path)[1] == 'room'                  # the old signature still works


def test_an_old_file_without_joint_loads_block_diagonal(tmp_path):
    path = tmp_path / 'old.yaml'
    path.write_text('frame_id: map\nstamp: 1.0\nlandmarks:\n'
                    '- {id: 16, x: 1.0, y: 2.0, covariance: [0.01, 0.002, 0.002, 0.02], '
                    'observations: 7}\n'
                    '- {id: 21, x: -0.5, y: 3.0, covariance: [0.03, 0.0, 0.0, 0.04]}\n')
    saved = load_saved_map(str(path))
    expected = np.zeros((4, 4))
    expected[:2, :2] = [[0.01, 0.002], [0.002, 0.02]]
    expected[2:, 2:] = [[0.03, 0.0], [0.0, 0.04]]
    np.testing.assert_array_equal(saved.joint, expected)
    assert saved.entries[21][2] == 0
    entries, frame = load_map(str(path))
    assert sorted(entries) == [16, 21] and frame == 'map'


def _write_with_joint(tmp_path, joint_rows):
    entries, joint = _correlated(n=2)
    path = str(tmp_path / 'map.yaml')
    save_map(path, entries, joint=joint)
    with open(path) as f:
        data = yaml.safe_load(f)
    data['joint_covariance'] = joint_rows(np.array(data['joint_covariance']))
    with open(path, 'w') as f:
        yaml.safe_dump(data, f)
    return path


def _asymmetric(J):
    J[0, 3] += 0.01
    return J.tolist()


def _indefinite(J):
    J[0:2, 2:4] = J[2:4, 0:2] = 10.0     # far beyond sqrt(var_i var_j)
    return J.tolist()


def _other_block(J):
    J[2, 2] *= 2.0
    return J.tolist()


def _nan(J):
    J[1, 2] = J[2, 1] = float('nan')
    return J.tolist()


@pytest.mark.parametrize('change, what', [
    (lambda J: J[:3, :3].tolist(), 'shape'),
    (lambda J: J[:, :3].tolist(), 'shape'),
    (lambda J: [[1.0, 'a', 0, 0]] * 4, 'list of rows of numbers'),
    (lambda J: 5, 'list of rows of numbers'),
    (_nan, 'non-finite'),
    (_asymmetric, 'not symmetric'),
    (_indefinite, 'positive semi-definite'),
    (_other_block, 'diagonal block 1'),
])
def test_a_bad_joint_covariance_is_a_clear_error(tmp_path, change, what):
    path = _write_with_joint(tmp_path, change)
    with pytest.raises(MapFileError, match=what):
        load_saved_map(path)
    with pytest.raises(MapFileError, match='joint_covariance'):
        load_map(path)


def test_save_map_refuses_a_joint_that_does_not_fit_the_entries(tmp_path):
    entries, joint = _correlated(n=2)
    with pytest.raises(ValueError, match='shape'):
        save_map(str(tmp_path / 'm.yaml'), entries, joint=joint[:3, :3])
    assert not (tmp_path / 'm.yaml').exists()


def test_a_slam_restart_on_the_saved_map_has_the_saved_joint_covariance(tmp_path):
    t, truth, twists, frames = synthetic_run(seed=11, duration=40.0)
    first = EkfSlamPipeline(start_params(truth))
    run_pipeline(first, t, twists, frames)
    joint = first.map_joint_covariance()
    # what makes the joint worth saving: the landmarks are correlated after SLAM
    sd = np.sqrt(np.diag(joint))
    corr = joint / np.outer(sd, sd)
    assert np.max(np.abs(corr - np.diag(np.diag(corr)))) > 0.3
    path = str(tmp_path / 'map.yaml')
    save_map(path, first.map_entries(), stamp=first.odom_time(), joint=joint)
    saved = load_saved_map(path)
    second = EkfSlamPipeline({'initial_pose': [float(v) for v in truth[0]]})
    second.set_prior_map(saved.entries, saved.joint)
    assert list(second.map_entries()) == list(first.map_entries())
    np.testing.assert_array_equal(second.map_joint_covariance(), joint)
    # the correlations survive a reset too (the prior map is kept with its joint)
    second.reset()
    np.testing.assert_array_equal(second.map_joint_covariance(), joint)
    # an old-style restart (no joint) would have dropped them: the test can fail
    third = EkfSlamPipeline()
    third.set_prior_map(saved.entries)
    assert np.max(np.abs(third.map_joint_covariance() - joint)) > 1e-4
