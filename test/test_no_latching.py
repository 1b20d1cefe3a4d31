"""No refusal latches: each message of the issue's table, fed in the middle of a seeded run
(or before its first message), is refused and counted, and the run ends exactly where the
clean run ends (the next good message is used as if the bad one had never come).

The control test switches the checks off and shows that the same messages do ruin the run, so
the equality is not trivially true.
"""
import numpy as np
import pytest

import attacks


@pytest.fixture(scope='module')
def clean():
    world, events, truth = attacks.seeded_events()
    runner = attacks.run(world, events)
    return world, events, truth, runner


def middle(events):
    points = attacks.insertion_points(events)
    return points[len(points) // 2]


@pytest.mark.parametrize('name', attacks.TABLE)
def test_a_bad_message_is_refused_counted_and_the_run_recovers(clean, name):
    world, events, truth, base = clean
    if name in attacks.FIRST:
        evs, counts = attacks.FIRST[name]
        runner = attacks.run(world, events, first=evs)
    else:
        make, counts = attacks.ATTACKS[name]
        i = middle(events)
        runner = attacks.run(world, events, {i: make(attacks.Context(events, i))})
    got, ref = attacks.counters(runner), attacks.counters(base)
    for key, n in counts.items():
        assert got[key] - ref[key] == n, (key, got[key], ref[key])
    # every good message used as in the clean run: same counts, same final estimate
    for k in ('odom', 'frames', 'updates', 'resets', 'landmarks_added'):
        assert got[k] == ref[k], (k, got[k], ref[k])
    pose, cov = runner.ekf.pose()
    pose0, cov0 = base.ekf.pose()
    assert np.allclose(pose, pose0, atol=1e-9, rtol=0), (pose - pose0)
    assert np.allclose(cov, cov0, atol=1e-12, rtol=1e-9)
    err, err0 = attacks.final_error(runner, truth), attacks.final_error(base, truth)
    assert abs(err[0] - err0[0]) < 1e-9 and err0[0] < 0.1, (err, err0)
    attacks.check_sane(runner)


def test_without_the_checks_the_same_messages_ruin_the_run(clean):
    world, events, truth, base = clean
    i = middle(events)
    c = attacks.Context(events, i)
    loose = {'max_linear_speed': 1e12, 'max_frame_lead': 1e12}
    for bad in ([('ekf_odom', c.t, [1e9, 0.0, 0.0], c.pose)],
                [('ekf_frame', c.t + 1e6, attacks.GOOD_MARKER)]):
        runner = attacks.new_runner(world)
        runner.ekf = type(runner.ekf)(dict(attacks.bundled.ekf_sim_params(), **loose))
        for k, ev in enumerate(events):
            if k == i:
                for b in bad:
                    attacks.feed(runner, b)
            attacks.feed(runner, ev)
        got = attacks.counters(runner)
        err = attacks.final_error(runner, truth)[0]
        if bad[0][0] == 'ekf_odom':     # the twist throws the pose far away
            assert err > 1.0, err
        else:
            # the future frame only waits in the queue (in stamp order, later frames pass
            # it); with the old rule every later frame was stale
            assert err < 0.1 and got['markers_stale'] == 0, (err, got['markers_stale'])
            assert got['frames'] == attacks.counters(base)['frames']
    assert attacks.counters(base)['markers_stale'] == 0
