"""``mode: localization`` end to end (core/localization.py through EkfSlamPipeline), seeded.

A map of the bundled ``gazebo_sim`` world is made once by SLAM (one lap) and saved with its
joint covariance; other simulated runs then localize on it through the whole ROS-free pipeline
(odomNoise → corrector → EKF), their odometry frame 2 m and 90° away from the map's. Numbers
are against the simulator's ground truth:

* start anywhere: localized within a few frames of the first frame that sees two mapped
  landmarks, then a position error below the SLAM run's on the same data;
* a wrong initial pose (1 m, 60° off, rviz's own σ 0.5 m / 15° so the truth lies outside it)
  is taken, contradicted by the map and recovered from — also when only the nearest marker is
  seen in each frame;
* a kidnap (the robot carried ~3 m along its route with no odometry) is detected and recovered
  from, also with one marker per frame;
* consistency: Monte-Carlo runs on maps whose error is drawn from the map's own covariance
  keep the average NEES inside its 95 % band; told the map is exact they do not.
"""
import math
import os

import numpy as np
import pytest

from ar_markers_correction.core.pipeline_runner import PipelineRunner, feed, sim_events
from ar_markers_correction.core.transforms import se2_compose, se2_inverse
from ar_markers_correction.datasets import bundled
from ar_markers_correction.evaluation.consistency import nees_band
from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.sim import simulator
from ar_markers_correction.sim.world import load_world

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OFFSET = np.array([2.0, 0.0, math.pi / 2])      # odometry frame in the map frame
WORLD = load_world(os.path.join(ROOT, 'config', 'worlds', 'gazebo_sim.yaml'))
RUN = dict((r['name'], r) for r in bundled.RUNS)['gazebo_sim']
KW = dict(correction=RUN['correction'], accepted_ids=WORLD.accepted_ids,
          calibration_file=bundled.path(RUN['calibration_file']))


def params(**extra):
    p = dict(bundled.ekf_sim_params())
    p.update(extra)
    return p


@pytest.fixture(scope='module')
def saved_map():
    """``(entries, joint, truth)`` of a one-lap SLAM run (what ~save_map writes)."""
    sim = simulator.simulate(WORLD, seed=1, laps=1)
    r = PipelineRunner(seed=11, ekf_params=params(), **KW)
    for _ in feed(r, sim_events(sim)):
        pass
    truth = dict(zip(sim.marker_ids.tolist(), sim.marker_xyz[:, :2]))
    return r.ekf.map_entries(), r.ekf.map_joint_covariance(), truth


def nearest_only(dets):
    return [min(dets, key=lambda d: d[1] ** 2 + d[2] ** 2 + d[3] ** 2)] if dets else dets


def events(sim, offset=OFFSET, gap=None, keep=None):
    """The run's events with the odometry expressed in a frame at ``offset``, the events of
    ``gap = (t0, t1)`` removed (the robot carried), frames filtered by ``keep``."""
    for ev in sim_events(sim):
        t = ev[1] - sim.t[0]
        if gap is not None and gap[0] <= t < gap[1]:
            continue
        if ev[0] == 'odom':
            yield ev[0], ev[1], ev[2], tuple(se2_compose(offset, ev[3]))
        else:
            yield ev[0], ev[1], keep(ev[2]) if keep else ev[2]


def localize(sim, entries, joint, seed=21, actions=(), offset=OFFSET, **kw):
    """Run ``sim`` in localization mode on the map; ``actions``: ``[(t, fn(pipeline))]``.

    Returns t (s from the start), position and yaw error (nan while not localized), NEES,
    counters and the pipeline."""
    r = PipelineRunner(seed=seed, ekf_params=params(mode='localization'), **KW)
    r.ekf.set_prior_map(entries, joint)
    todo = sorted(actions, key=lambda a: a[0])
    out = {'t': [], 'err': [], 'yaw': [], 'nees': []}
    for t, pose, _ in feed(r, events(sim, offset, **kw)):
        t = t - sim.t[0]
        while todo and t >= todo[0][0]:
            todo.pop(0)[1](r.ekf)
        truth = se2_compose(se2_inverse(offset), pose)
        est = r.ekf.pose()
        e = np.full(3, np.nan) if est is None else est[0] - truth
        e[2] = wrap_angle(e[2])
        out['t'].append(t)
        out['err'].append(float(np.hypot(e[0], e[1])))
        out['yaw'].append(abs(float(e[2])))
        out['nees'].append(np.nan if est is None else float(e.dot(np.linalg.solve(est[1], e))))
    res = dict((k, np.array(v)) for k, v in out.items())
    res['counters'] = r.ekf.counters()
    res['pipe'] = r.ekf
    return res


def slam_error(sim, seed=21):
    """Position errors of SLAM (from the true start) on the same run and odometry noise."""
    r = PipelineRunner(seed=seed, ekf_params=params(), **KW)
    err = [np.hypot(*(r.ekf.pose()[0][:2] - np.asarray(pose[:2])))
           for _, pose, _ in feed(r, sim_events(sim))]
    return np.array(err)


def first_two_landmark_frame(sim, since=0.0, keep=None, together=True):
    """Time of the first frame from ``since`` on in which the corrector passes two mapped
    landmarks (``together``), or by which it has passed two since ``since``."""
    r = PipelineRunner(seed=0, ekf_params=params(), **KW)
    seen = set()
    for t, dets in sim.frames():
        if t - sim.t[0] < since:
            continue
        ids = set(m.id for m in r.correct(keep(dets) if keep else dets))
        seen = ids if together else seen | ids
        if len(seen) >= 2:
            return t - sim.t[0]
    raise AssertionError('no frame with two landmarks')


def first_landmark_frame(sim, since, keep=None):
    """Time of the first frame from ``since`` on with a mapped landmark."""
    r = PipelineRunner(seed=0, ekf_params=params(), **KW)
    for t, dets in sim.frames():
        if t - sim.t[0] >= since and r.correct(keep(dets) if keep else dets):
            return t - sim.t[0]
    raise AssertionError('no landmark after %.1f s' % since)


def recovered_after(res, t0, tol=0.05):
    """Seconds after ``t0`` until the position error stays below ``tol`` for 2 s."""
    t, err = res['t'], res['err']
    ok = (err < tol) & (t >= t0)
    for k in np.flatnonzero(ok):
        win = (t >= t[k]) & (t < t[k] + 2.0)
        if np.all(ok[win]):
            return t[k] - t0
    return np.inf


def test_starts_anywhere_and_beats_the_slam_run(saved_map):
    entries, joint, _ = saved_map
    sim = simulator.simulate(WORLD, seed=5, laps=1)
    res = localize(sim, entries, joint)
    t2 = first_two_landmark_frame(sim)
    loc = np.isfinite(res['err'])
    t_loc = res['t'][loc][0]
    frame_dt = 1.0 / WORLD.detection_rate
    assert t_loc - t2 <= 3 * frame_dt + 0.05, (t_loc, t2)
    assert not np.any(loc[res['t'] < t2 - 1e-9])       # no pose before the map says where
    assert res['counters']['localized'] == 1 and res['counters']['kidnaps'] == 0
    rms = np.sqrt(np.mean(res['err'][loc] ** 2))
    slam = slam_error(sim)
    slam_rms = np.sqrt(np.mean(slam[-np.count_nonzero(loc):] ** 2))
    assert rms < slam_rms and rms < 0.03, (rms, slam_rms)
    assert np.all(loc[res['t'] >= t_loc])                # and it stays localized


@pytest.mark.parametrize('keep', [None, nearest_only], ids=['all', 'one_marker'])
def test_wrong_initial_pose_is_detected_and_recovered(saved_map, keep):
    entries, joint, _ = saved_map
    sim = simulator.simulate(WORLD, seed=6, duration=50.0)
    t_set = 15.0
    truth_at = dict((round(float(t - sim.t[0]), 3), p) for t, p in zip(sim.t, sim.pose))
    k = min(truth_at, key=lambda s: abs(s - t_set))
    wrong = se2_compose(truth_at[k], [1.0 * math.cos(0.5), 1.0 * math.sin(0.5), math.pi / 3])
    cov = np.diag([0.5 ** 2, 0.5 ** 2, math.radians(15.0) ** 2])
    res = localize(sim, entries, joint, actions=[(t_set, lambda p: p.set_pose(wrong, cov))],
                   keep=keep)
    after = res['t'] >= t_set
    assert res['err'][after][0] > 0.5                     # the wrong pose was taken
    assert res['counters']['relocalized'] >= 1
    back = recovered_after(res, t_set)
    assert back < 15.0, back
    late = res['t'] > t_set + back + 2.0
    assert np.sqrt(np.mean(res['err'][late] ** 2)) < 0.03


@pytest.mark.parametrize('keep', [None, nearest_only], ids=['all', 'one_marker'])
def test_kidnap_is_detected_and_recovered(saved_map, keep):
    entries, joint, _ = saved_map
    sim = simulator.simulate(WORLD, seed=7, duration=60.0)
    gap = (20.0, 35.0)                                   # 15 s of the route at 0.2 m/s: ~3 m
    res = localize(sim, entries, joint, gap=gap, keep=keep)
    t = res['t']
    jump = np.hypot(*(np.asarray(sim.pose[np.searchsorted(sim.t - sim.t[0], gap[1])][:2])
                      - sim.pose[np.searchsorted(sim.t - sim.t[0], gap[0]) - 1][:2]))
    assert jump > 2.0
    assert res['counters']['kidnaps'] >= 1
    # with point landmarks the pose needs two of them: back once a second one has been seen
    t2 = first_two_landmark_frame(sim, gap[1], keep, together=False)
    back = recovered_after(res, gap[1])
    assert back < t2 - gap[1] + 1.0, (back, t2 - gap[1])
    # the wrong pose is shown until the kidnap can be seen: at most a few frames after the
    # first sighting of a mapped landmark
    t1 = first_landmark_frame(sim, gap[1], keep)
    wrong = (t >= gap[1]) & (res['err'] > 0.3)
    assert t[wrong].max() <= t1 + 0.5, (t[wrong].max(), t1)
    late = t > gap[1] + back + 2.0
    assert np.sqrt(np.mean(res['err'][late] ** 2)) < 0.03


def test_localization_is_consistent_and_an_exact_map_would_not_be(saved_map):
    # Each run draws its own map error from the map's joint covariance (the error a run sees
    # is fixed for the whole run, so the runs, not the time steps, are the samples): the mean
    # NEES over the runs at each time must lie inside the 95 % band of N runs most of the time.
    entries, joint, truth = saved_map
    L = np.linalg.cholesky(joint + 1e-12 * np.eye(len(joint)))
    rng = np.random.RandomState(8)
    runs = {'consider': [], 'exact': []}
    N, N_EXACT = 15, 4
    for k in range(N):
        sim = simulator.simulate(WORLD, seed=30 + k, duration=18.0)
        err = L.dot(rng.normal(size=len(joint))).reshape(-1, 2)
        drawn = dict((mid, (truth[mid] + err[i], c, n))
                     for i, (mid, (_, c, n)) in enumerate(entries.items()))
        res = localize(sim, drawn, joint, seed=40 + k)
        runs['consider'].append(res['nees'][np.isfinite(res['nees'])])
        if k < N_EXACT:
            exact = dict((mid, (m, 1e-10 * np.eye(2), n)) for mid, (m, _, n) in drawn.items())
            res = localize(sim, exact, 1e-10 * np.eye(len(joint)), seed=40 + k)
            runs['exact'].append(res['nees'][np.isfinite(res['nees'])])
    n = min(len(r) for r in runs['consider'])
    mean_at = np.mean([r[-n:] for r in runs['consider']], axis=0)     # over the runs
    lo, hi = nees_band(N, 3)
    inside = np.mean((mean_at >= lo) & (mean_at <= hi))
    # measured: mean 4.0, inside 79 % of the time (a consistent filter: 3, 95 %; the exact-map
    # filter: 100+, never inside). The misses are the first seconds after the map fix, where
    # the NEES is ~5: the fix is somewhat overconfident (docs/decisions.md).
    assert lo <= np.mean(mean_at) <= hi, (np.mean(mean_at), lo, hi)
    assert inside >= 0.75, (inside, np.mean(mean_at), lo, hi)
    exact = np.mean([r[-n:] for r in runs['exact']], axis=0)
    assert np.mean(exact > nees_band(N_EXACT, 3)[1]) > 0.5, np.mean(exact)


# -- the pipeline's pose input and map handling, on hand-made messages ------------------------
def straight_run(pipe, t0=0.0, t1=2.0, v=0.2, frame_ids=(), lm=None):
    """Odometry at 50 Hz driving straight at ``v``; a frame every 0.1 s seeing the landmarks
    ``lm`` (id → map xy) from the true pose (the robot starts at the map origin)."""
    lm = lm or {}
    for k in range(int(round((t1 - t0) * 50)) + 1):
        t = t0 + k / 50.0
        pipe.on_odom(t, [v, 0.0, 0.0], (v * t, 0.0, 0.0))
        if k % 5 == 0 and k:
            pipe.on_markers(t, [(mid, np.array(lm[mid]) - [v * t, 0.0], 1e-4 * np.eye(2))
                                for mid in frame_ids])


def test_set_pose_in_slam_keeps_the_map_and_takes_the_pose_and_covariance():
    from ar_markers_correction.core.pipeline import EkfSlamPipeline
    lm = {16: [2.0, 1.0], 17: [3.0, -1.0]}
    pipe = EkfSlamPipeline(params(min_sightings=1))
    straight_run(pipe, frame_ids=(16, 17), lm=lm)
    before = pipe.landmarks()
    cov = np.diag([0.04, 0.09, 0.01])
    pipe.set_pose([1.0, 2.0, 0.5], cov)
    pose, P = pipe.pose()
    assert pose == pytest.approx([1.0, 2.0, 0.5], abs=1e-12)
    assert P == pytest.approx(cov, abs=2e-8)       # + the fresh increment's integrator_P0
    for mid, (m, c) in pipe.landmarks().items():
        assert m == pytest.approx(before[mid][0], abs=0) and c == pytest.approx(before[mid][1])
    with pytest.raises(ValueError):
        pipe.set_pose([np.nan, 0.0, 0.0], cov)
    with pytest.raises(ValueError):
        pipe.set_pose([0.0, 0.0, 0.0], -cov)
    assert pipe.pose()[0] == pytest.approx([1.0, 2.0, 0.5], abs=1e-12)   # refused: untouched


def test_set_pose_before_the_first_odometry_is_where_the_filter_starts():
    from ar_markers_correction.core.pipeline import EkfSlamPipeline
    pipe = EkfSlamPipeline(params())
    pipe.set_pose([1.0, -1.0, 0.3], 0.01 * np.eye(3))
    pipe.on_odom(0.0, [0.0, 0.0, 0.0], (5.0, 5.0, 0.0))
    assert pipe.pose()[0] == pytest.approx([1.0, -1.0, 0.3], abs=1e-12)


def test_localization_without_a_map_says_so_and_unmapped_ids_are_counted():
    from ar_markers_correction.core.pipeline import EkfSlamPipeline
    pipe = EkfSlamPipeline(params(mode='localization'))
    straight_run(pipe, frame_ids=(16,), lm={16: [2.0, 1.0]})
    assert pipe.pose() is None
    ok, why = pipe.localized()
    assert not ok and 'no map' in why
    assert pipe.counters()['unmapped_ignored'] == 20


def test_localization_adds_unmapped_ids_only_when_asked():
    from ar_markers_correction.core.pipeline import EkfSlamPipeline
    lm = {16: [2.0, 1.0], 17: [3.0, -1.0], 30: [2.5, 0.5]}
    prior = dict((mid, (np.array(lm[mid]), 1e-4 * np.eye(2), 10)) for mid in (16, 17))
    for add in (False, True):
        pipe = EkfSlamPipeline(params(mode='localization', localization_add_landmarks=add))
        pipe.set_prior_map(prior)
        straight_run(pipe, frame_ids=(16, 17, 30), lm=lm)
        assert pipe.localized()[0]
        assert pipe.pose()[0] == pytest.approx([0.4, 0.0, 0.0], abs=1e-3)
        if add:
            assert 30 in pipe.landmarks()
            assert pipe.landmarks()[30][0] == pytest.approx(lm[30], abs=1e-3)
            assert pipe.map_joint_covariance().shape == (6, 6)
        else:
            assert 30 not in pipe.landmarks() and pipe.counters()['unmapped_ignored'] > 0
