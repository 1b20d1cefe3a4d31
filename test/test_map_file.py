"""map_file (the saved landmark map) and EkfSlamPipeline.set_prior_map (starting on it)."""
import math

import numpy as np
import pytest

from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.core.map_file import MapFileError, load_map, save_map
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
