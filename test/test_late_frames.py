"""Late and reordered marker frames are applied at their own stamp (core/rewind.py): the
estimate equals the in-order run's.

The EKF's inputs of a seeded simulated run (noisy odometry, corrected markers) are fed twice:
on time (each frame when its stamp comes, before the odometry that reaches it) and with each
frame delayed by a seeded random 0-1 s, so that frames arrive behind the odometry and out of
order. Re-filtering repeats the in-order arithmetic, so the two final states agree to
rounding (asserted 1e-9; they come out bit-identical).
"""
import numpy as np
import pytest

from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.core.pipeline_runner import arrival_order, ekf_inputs
from ar_markers_correction.core.map_file import block_diagonal
from ar_markers_correction.datasets import bundled
from ar_markers_correction.sim import simulator
from ar_markers_correction.sim.world import load_world


@pytest.fixture(scope='module')
def inputs():
    """What the EKF reads in a 40 s run (stamps from 100 s: a zero stamp is refused)."""
    world = load_world(bundled.path('config/worlds/cirs_real.yaml'))
    return ekf_inputs(simulator.simulate(world, seed=21, duration=40.0), t0=100.0, seed=4)


def deliver(odom, frames, delays):
    return arrival_order(odom, frames, delays)


def run(events, params=None, history=False, prior=None):
    ekf = EkfSlamPipeline(params, history=history)
    if prior is not None:
        ekf.set_prior_map(prior, block_diagonal([c for _, c, _ in prior.values()]))
    for kind, msg in events:
        if kind == 'odom':
            ekf.on_odom(*msg)
        else:
            ekf.on_markers(*msg)
    return ekf


def state(ekf):
    if ekf.localizer is not None:
        pose = ekf.pose()
        return np.concatenate([pose[0], pose[1].ravel()])
    return np.concatenate([ekf.slam.get_x(), ekf.slam.get_P().ravel()])


def delays(n, high, seed=3):
    return np.random.default_rng(seed).uniform(0.0, high, n)


def test_frames_delayed_up_to_1s_and_reordered_give_the_in_order_state(inputs):
    odom, frames = inputs
    on_time = run(deliver(odom, frames, np.zeros(len(frames))))
    d = delays(len(frames), 1.0)
    late = run(deliver(odom, frames, d))
    order = np.argsort(np.arange(len(frames)) + d * 15.0)      # frames come 15 Hz
    assert np.any(np.diff(order) < 0), 'the delivery must reorder frames'
    c_on, c_late = on_time.counters(), late.counters()
    assert c_on['markers_refiltered'] == 0 and c_late['markers_refiltered'] > 0.3 * len(frames)
    assert c_late['markers_too_old'] == c_late['markers_stale'] == 0
    for k in ('frames', 'updates', 'gated', 'landmarks_added', 'misreads_suspected'):
        assert c_late[k] == c_on[k], k
    assert c_on['landmarks_added'] >= 4
    assert late.landmark_count() == on_time.landmark_count()
    assert np.allclose(state(late), state(on_time), rtol=0, atol=1e-9)
    assert np.allclose(late.pose()[0], on_time.pose()[0], rtol=0, atol=1e-9)


def test_without_refiltering_the_same_delivery_loses_frames_and_moves_the_estimate(inputs):
    odom, frames = inputs
    on_time = run(deliver(odom, frames, np.zeros(len(frames))))
    late = run(deliver(odom, frames, delays(len(frames), 1.0)),
               {'refilter_late_frames': False})
    c = late.counters()
    assert c['markers_stale'] > 0.3 * len(frames) and c['markers_refiltered'] == 0
    assert c['frames'] + c['markers_stale'] + len(late.timeline.pending) == len(frames)
    assert not np.allclose(state(late), state(on_time), rtol=0, atol=1e-6)


def test_frames_older_than_the_history_are_counted_too_old(inputs):
    odom, frames = inputs
    d = np.zeros(len(frames))
    d[100:110] = 3.0                    # beyond max_marker_age = 2 s behind the odometry
    ekf = run(deliver(odom, frames, d))
    c = ekf.counters()
    assert c['markers_too_old'] == 10
    assert c['frames'] + len(ekf.timeline.pending) == len(frames) - 10
    # those 10 frames left out on time give the same state
    keep = [f for k, f in enumerate(frames) if not 100 <= k < 110]
    ref = run(deliver(odom, keep, np.zeros(len(keep))))
    assert np.allclose(state(ekf), state(ref), rtol=0, atol=1e-9)


def test_the_recorded_history_is_the_in_order_one(inputs):
    odom, frames = inputs
    on_time = run(deliver(odom, frames, np.zeros(len(frames))), history=True)
    late = run(deliver(odom, frames, delays(len(frames), 1.0)), history=True)
    a, b = on_time.recorder.history, late.recorder.history
    assert [f[0] for f in b.frames] == [f[0] for f in a.frames]
    assert np.allclose([f[2] for f in b.frames], [f[2] for f in a.frames], rtol=0, atol=1e-9)
    sa, sb = on_time.smooth(), late.smooth()
    assert np.allclose(sa.pose, sb.pose, rtol=0, atol=1e-9)


@pytest.mark.parametrize('add', [False, True])
def test_localization_mode_refilters_too(inputs, add):
    """On the map of the run (with ``add``: two of its landmarks left out, added on the way
    as fixed landmarks, which the saved states must not share)."""
    odom, frames = inputs
    mapped = run(deliver(odom, frames, np.zeros(len(frames))))
    prior = mapped.map_entries()
    if add:
        for mid in list(prior)[-2:]:
            del prior[mid]
    params = {'mode': 'localization', 'localization_add_landmarks': add}
    on_time = run(deliver(odom, frames, np.zeros(len(frames))), params, prior=prior)
    late = run(deliver(odom, frames, delays(len(frames), 1.0, seed=8)), params, prior=prior)
    assert on_time.localized()[0] and late.localized()[0]
    c_on, c_late = on_time.counters(), late.counters()
    assert c_late['markers_refiltered'] > 0
    for k in ('updates', 'gated', 'localized', 'kidnaps', 'landmarks_added'):
        assert c_late[k] == c_on[k], k
    assert c_on['landmarks_added'] == (2 if add else 0)
    assert late.landmark_count() == on_time.landmark_count()
    assert np.allclose(state(late), state(on_time), rtol=0, atol=1e-9)


def test_the_kept_increment_states_give_the_recomputed_increments(inputs, monkeypatch):
    """``Timeline.increment_to`` takes the segments that end by a frame's stamp from the
    states kept after each (``_after``) instead of integrating them again: the same
    arithmetic, so the run equals one without the kept states bit for bit (on time and with
    late, re-filtered frames)."""
    from ar_markers_correction.core import timeline
    odom, frames = inputs

    def run(events):                 # as the node and the offline runner: a pose per odom
        ekf = EkfSlamPipeline()
        for kind, msg in events:
            if kind == 'odom':
                ekf.on_odom(*msg)
                ekf.pose()
            else:
                ekf.on_markers(*msg)
        return ekf
    for d in (np.zeros(len(frames)), delays(len(frames), 1.0)):
        fast = run(deliver(odom, frames, d))
        used = []
        real = timeline.Timeline._integrated_before

        def spy(self, stamp):
            out = real(self, stamp)
            used.append(out[1])
            return out
        monkeypatch.setattr(timeline.Timeline, '_integrated_before', spy)
        run(deliver(odom, frames, d))
        assert sum(1 for k in used if k > 0) > len(frames) // 5    # the kept states used
        monkeypatch.setattr(timeline.Timeline, '_note_after',
                            lambda self, integ: setattr(self, '_after', None))
        slow = run(deliver(odom, frames, d))
        monkeypatch.undo()
        np.testing.assert_array_equal(state(fast), state(slow))
        np.testing.assert_array_equal(np.concatenate([np.ravel(v) for v in fast.pose()]),
                                      np.concatenate([np.ravel(v) for v in slow.pose()]))
