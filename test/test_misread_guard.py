"""A detector that misreads ids (aruco_ros' ALL_DICTS read marker 24 as 177 in 15 % of its
sightings, docs/realsense.md §6) must not corrupt the map: an accepted id appearing at another
marker's place in 10 % of the frames leaves the map and the pose as in the clean run (numbers
against the truth), and the misreads are counted. The same streams with the guard switched off
(``init_min_fraction: 0``, ``init_exclusion: 0``) do corrupt them: the test can fail.

The run is test_ekf_pipeline's seeded synthetic circle among five landmarks (15 Hz frames)."""
import numpy as np
import pytest

from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.filters.angles import wrap_angle
from test_ekf_pipeline import LANDMARKS, run_pipeline, start_params, synthetic_run

#: misread id of each marker: another landmark's id, or 23 (accepted, no such marker)
OTHER_LANDMARK = {16: 18, 17: 19, 18: 20, 19: 16, 20: 17}
NOT_IN_WORLD = dict((m, 23) for m in LANDMARKS)
GUARD_OFF = {'init_min_fraction': 0.0, 'init_exclusion': 0.0}


def misread(frames, relabel, rate=0.1, seed=5):
    """``frames`` with, in ``rate`` of those that see a marker, one of them read as
    ``relabel[id]``; returns (frames, number of misread sightings)."""
    rng = np.random.RandomState(seed)
    out, n = [], 0
    for t, seen in frames:
        seen = list(seen)
        if seen and rng.rand() < rate:
            k = rng.randint(len(seen))
            mid, z, R = seen[k]
            seen[k] = (relabel[mid], z, R)
            n += 1
        out.append((t, seen))
    return out, n


def errors(pipe, poses, truth):
    """(final position error m, final |yaw error| rad, position RMSE m over the run,
    {id: landmark error m})."""
    d = np.linalg.norm(poses[:, :2] - truth[:, :2], axis=1)
    lm = dict((mid, float(np.linalg.norm(mean - LANDMARKS.get(mid, (np.inf, np.inf)))))
              for mid, (mean, _) in pipe.landmarks().items())
    return (float(d[-1]), abs(float(wrap_angle(poses[-1, 2] - truth[-1, 2]))),
            float(np.sqrt(np.mean(d ** 2))), lm)


@pytest.fixture(scope='module')
def run():
    return synthetic_run(seed=21)


def _run(run, frames, params=None):
    t, truth, twists, _ = run
    p = start_params(truth)
    p.update(params or {})
    pipe = EkfSlamPipeline(p)
    poses = run_pipeline(pipe, t, twists, frames)
    return pipe, errors(pipe, poses, truth)


@pytest.fixture(scope='module')
def clean(run):
    return _run(run, run[3])


def test_the_clean_run_maps_every_landmark_within_5_cm(clean):
    pipe, (final, yaw, rmse, lm) = clean
    assert sorted(lm) == sorted(LANDMARKS)
    assert max(lm.values()) < 0.05 and final < 0.05 and rmse < 0.05
    assert pipe.counters()['misreads_suspected'] == 0


@pytest.mark.parametrize('relabel', [OTHER_LANDMARK, NOT_IN_WORLD],
                         ids=['another_landmarks_id', 'an_id_not_in_the_world'])
def test_a_10_percent_misread_stream_leaves_map_and_pose_as_in_the_clean_run(
        run, clean, relabel):
    frames, n = misread(run[3], relabel)
    assert n > 60
    pipe, (final, yaw, rmse, lm) = _run(run, frames)
    _, (final0, yaw0, rmse0, lm0) = clean
    assert sorted(lm) == sorted(lm0)                 # no landmark added, none lost
    for mid in lm0:                # each error within 1 cm of the clean run's
        assert abs(lm[mid] - lm0[mid]) < 0.01, (mid, lm[mid], lm0[mid])
    assert abs(final - final0) < 0.01 and abs(rmse - rmse0) < 0.01 and abs(yaw - yaw0) < 0.01
    c = pipe.counters()
    # every misread is counted: at a mapped landmark's place (suspected), or gated against
    # its own landmark, or still a candidate that never entered
    assert c['misreads_suspected'] + c['gated'] >= 0.9 * n, (c, n)


@pytest.mark.parametrize('relabel', [OTHER_LANDMARK, NOT_IN_WORLD],
                         ids=['another_landmarks_id', 'an_id_not_in_the_world'])
def test_without_the_guard_the_misreads_corrupt_the_map(run, clean, relabel):
    frames, _ = misread(run[3], relabel)
    _, (final, yaw, rmse, lm) = _run(run, frames, GUARD_OFF)
    _, (final0, yaw0, rmse0, lm0) = clean
    wrong = sorted(lm) != sorted(lm0) or max(abs(lm.get(m, np.inf) - lm0[m]) for m in lm0) > 0.1
    assert wrong, lm
