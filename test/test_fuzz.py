"""Fuzz: every malformed message of :mod:`attacks` (the issue's table, its first paragraph and
the rest of the 43 attacks), several times each in a seeded random order, in one seeded run
through the three nodes' cores, each followed by good data.

After each attack (and the good message after it) the nodes are alive (no exception), the
estimate finite and its covariance symmetric PSD; at the end every attack was counted by its
counter, the good messages were all used and the run recovered: its final estimate is the
clean run's (to 1 mm: an attack frame that passes the stamp checks steps the filter like an
empty frame). A frame of 10,000 markers is cut to the per-frame caps (counted), so its cost
is bounded.
"""
import numpy as np

import attacks

SEED = 20261215
REPEAT = 2            # each attack this many times
GAP = 8               # insertion points skipped between two attacks (good data in between)


def test_every_attack_is_survived_counted_and_recovered_from():
    world, events, truth = attacks.seeded_events(seed=5, duration=24.0)
    clean = attacks.run(world, events)
    rng = np.random.default_rng(SEED)
    names = sorted(attacks.ATTACKS) * REPEAT
    names = [names[k] for k in rng.permutation(len(names))]
    points = attacks.insertion_points(events)[5::GAP]
    assert len(points) >= len(names)
    where = sorted(rng.choice(len(points), size=len(names), replace=False))
    inserted, expected = {}, {}
    for name, p in zip(names, where):
        i = points[p]
        make, counts = attacks.ATTACKS[name]
        inserted[i] = make(attacks.Context(events, i))
        for key, n in counts.items():
            expected[key] = expected.get(key, 0) + n
    runner = attacks.run(world, events, inserted, check=lambda r, i: attacks.check_sane(r))
    attacks.check_sane(runner)
    got, ref = attacks.counters(runner), attacks.counters(clean)
    for key, n in expected.items():
        assert got[key] - ref[key] == n, (key, got[key] - ref[key], n)
    # the attack frames that passed the stamp checks step the filter (an empty frame would
    # too: the odometry piece around their stamp is integrated in two parts, which moves the
    # final pose by ~0.1 mm): frames are counted, their bad sightings not used
    for k in ('odom', 'updates', 'resets', 'landmarks_added', 'gated'):
        assert got[k] == ref[k], (k, got[k], ref[k])
    assert sorted(runner.ekf.landmarks()) == sorted(clean.ekf.landmarks())
    pose, pose0 = runner.ekf.pose()[0], clean.ekf.pose()[0]
    assert np.allclose(pose, pose0, atol=1e-3, rtol=0), pose - pose0
    err, err0 = attacks.final_error(runner, truth), attacks.final_error(clean, truth)
    assert abs(err[0] - err0[0]) < 1e-3 and err0[0] < 0.1, (err, err0)
