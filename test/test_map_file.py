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
