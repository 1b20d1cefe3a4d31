"""Malformed messages for the robustness tests (test_no_latching.py, test_fuzz.py).

A seeded simulated run of the cirs_real world goes through the three nodes' cores
(:class:`pipeline_runner.PipelineRunner`: odomNoise → corrector → EKF-SLAM), its stamps moved
to ``T0 + t`` as a robot's would be (so that a zero stamp means "not set"). An attack is a
list of events inserted between two odometry messages of the run:

* ``('odom', t, (v, w), pose)``: a /odom message (odomNoise, then the EKF);
* ``('ekf_odom', t, [vx, vy, w], pose)``: a message on /odomNoise (the EKF directly);
* ``('frame', t, [(id, x, y, z), ...])``: a MarkerArray (corrector, then the EKF);
* ``('ekf_frame', t, [(id, xy, cov), ...])``: a PointArray (the EKF directly).

Each attack of :data:`ATTACKS` names the counter that must count it. ``python3
test/attacks.py`` prints the issue's table re-measured (refused, counted, recovered).
"""
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, 'src'))

from ar_markers_correction.core.pipeline_runner import PipelineRunner, sim_events  # noqa: E402
from ar_markers_correction.datasets import bundled  # noqa: E402
from ar_markers_correction.filters.angles import wrap_angle  # noqa: E402
from ar_markers_correction.sim import simulator  # noqa: E402
from ar_markers_correction.sim.world import load_world  # noqa: E402

T0 = 1000.0
NAN = float('nan')
GOOD_MARKER = [(16, np.array([1.5, 0.1]), np.eye(2) * 1e-3)]


def seeded_events(seed=3, duration=14.0):
    """``(world, events, truth)`` of a seeded run: events as :func:`sim_events` gives them,
    stamps + T0; ``truth`` the final true pose."""
    world = load_world(os.path.join(ROOT, 'config', 'worlds', 'cirs_real.yaml'))
    sim = simulator.simulate(world, seed=seed, duration=duration)
    events = [(ev[0], ev[1] + T0) + tuple(ev[2:]) for ev in sim_events(sim)]
    return world, events, np.asarray(sim.pose[-1], dtype=float)


def new_runner(world, seed=4):
    return PipelineRunner(seed=seed, accepted_ids=world.accepted_ids,
                          ekf_params=bundled.ekf_sim_params())


def feed(runner, ev):
    """Feed one event (module docstring) to ``runner``."""
    kind, t = ev[0], ev[1]
    if kind == 'odom':
        runner.odom(t, ev[2][0], ev[2][1], ev[3])
    elif kind == 'ekf_odom':
        runner.ekf.on_odom(t, ev[2], ev[3])
    elif kind == 'frame':
        corrected = runner.correct(ev[2])
        if corrected:
            runner.frame(t, corrected)
    else:
        runner.ekf.on_markers(t, ev[2])


def counters(runner):
    """Every counter of the three cores in one dict: the EKF's, ``noise_<status>`` and
    ``corrector_<reason>``, ``corrector_cut``."""
    out = dict(runner.ekf.counters())
    out.update(('noise_' + k, n) for k, n in runner.noisy.refused.items())
    out.update(('corrector_' + k, n) for k, n in runner.corrector.rejected.items())
    out['corrector_cut'] = runner.markers_cut
    return out


def insertion_points(events):
    """Indices ``i`` with odometry at ``i - 1`` and ``i`` (no frame between them): an attack
    inserted there, stamped between the two, makes no later good message stale."""
    return [i for i in range(1, len(events))
            if events[i][0] == 'odom' and events[i - 1][0] == 'odom']


class Context(object):
    """Where an attack goes: ``t`` between two odometry stamps, ``prev`` the stamp before,
    ``pose`` the last true pose."""

    def __init__(self, events, i):
        self.prev = events[i - 1][1]
        self.t = 0.5 * (self.prev + events[i][1])
        self.pose = events[i - 1][3]

    def nan_yaw(self):
        return (self.pose[0], self.pose[1], NAN)


def _many(n, make):
    return [make(k) for k in range(n)]


#: name → (events of the attack at a :class:`Context`, {counter: by how much it grows}).
ATTACKS = {
    # the table
    'twist 1e9 m/s on /odom': (lambda c: [('odom', c.t, (1e9, 0.0), c.pose)],
                               {'noise_implausible': 1}),
    'twist 1e9 m/s on /odomNoise': (lambda c: [('ekf_odom', c.t, [1e9, 0.0, 0.0], c.pose)],
                                    {'odom_implausible': 1}),
    'reset with a NaN orientation on /odom': (
        lambda c: [('odom', c.t - 100.0, (0.1, 0.0), c.nan_yaw())], {'noise_non_finite': 1}),
    'reset with a NaN orientation on /odomNoise': (
        lambda c: [('ekf_odom', c.t - 100.0, [0.1, 0.0, 0.0], c.nan_yaw())],
        {'odom_bad_origin': 1}),
    'MarkerArray 1e6 s ahead': (lambda c: [('frame', c.t + 1e6, [(16, 0.1, 0.0, 1.5)])],
                                {'markers_future': 1}),
    'PointArray 1e6 s ahead': (lambda c: [('ekf_frame', c.t + 1e6, GOOD_MARKER)],
                               {'markers_future': 1}),
    'zero stamp on /odom': (lambda c: [('odom', 0.0, (0.1, 0.0), c.pose)],
                            {'noise_zero_stamp': 1}),
    'zero stamp on /odomNoise': (lambda c: [('ekf_odom', 0.0, [0.1, 0.0, 0.0], c.pose)],
                                 {'odom_zero_stamp': 1}),
    # the first paragraph and the rest of the 43
    'new id with sigma 1e9 (3 sightings)': (lambda c: _many(3, lambda k: (
        'ekf_frame', c.t + 1e-5 * k, [(99, np.array([1.0, 0.2]), np.eye(2) * 1e18)])),
        {'markers_implausible': 3}),
    'detection at x = 1e9': (lambda c: [('frame', c.t, [(16, 1e9, 0.0, 1.0)])],
                             {'corrector_implausible': 1}),
    '10,000-marker MarkerArray': (lambda c: [('frame', c.t, _many(10000, lambda k: (
        16 + k % 8, 1e9, 0.0, 1.0)))], {'corrector_cut': 9900, 'corrector_implausible': 100}),
    '10,000-marker PointArray of new ids': (lambda c: [('ekf_frame', c.t, _many(10000, lambda k: (
        1000 + k, np.array([2.0, 0.01 * k]), np.eye(2) * 1e-3)))], {'markers_cut': 9900}),
    'NaN twist on /odom': (lambda c: [('odom', c.t, (NAN, 0.0), c.pose)],
                           {'noise_non_finite': 1}),
    'inf twist on /odomNoise': (lambda c: [('ekf_odom', c.t, [0.0, 0.0, math.inf], c.pose)],
                                {'odom_non_finite': 1}),
    'NaN stamp on /odomNoise': (lambda c: [('ekf_odom', NAN, [0.1, 0.0, 0.0], c.pose)],
                                {'odom_non_finite': 1}),
    'odometry 10 s ahead on /odom': (lambda c: [('odom', c.t + 10.0, (0.1, 0.0), c.pose)],
                                     {'noise_future': 1}),
    'odometry 10 s ahead on /odomNoise': (
        lambda c: [('ekf_odom', c.t + 10.0, [0.1, 0.0, 0.0], c.pose)], {'odom_future': 1}),
    'twist 2 m/s on /odomNoise': (lambda c: [('ekf_odom', c.t, [2.0, 0.0, 0.0], c.pose)],
                                  {'odom_implausible': 1}),
    'duplicate odometry on /odomNoise': (lambda c: [('ekf_odom', c.prev, [0.1, 0.0, 0.0],
                                                     c.pose)], {'odom_stale': 1}),
    'NaN sighting in a PointArray': (lambda c: [('ekf_frame', c.t, [(16, np.array([NAN, 0.0]),
                                                                     np.eye(2))])],
                                     {'markers_non_finite': 1}),
    'negative variance in a PointArray': (lambda c: [('ekf_frame', c.t, [(
        16, np.array([1.5, 0.1]), np.diag([-1.0, 1e-3]))])], {'markers_implausible': 1}),
    'sighting 1e9 m away': (lambda c: [('ekf_frame', c.t, [(16, np.array([1e9, 0.0]),
                                                            np.eye(2) * 1e-3)])],
                            {'markers_implausible': 1}),
    'zero-stamp PointArray': (lambda c: [('ekf_frame', 0.0, GOOD_MARKER)],
                              {'markers_zero_stamp': 1}),
    'NaN detection': (lambda c: [('frame', c.t, [(16, NAN, 0.0, 1.0)])],
                      {'corrector_non_finite': 1}),
    'detection behind the camera': (lambda c: [('frame', c.t, [(16, 0.1, 0.0, -1.0)])],
                                    {'corrector_behind_camera': 1}),
}
#: The rows of the issue's table.
TABLE = ('twist 1e9 m/s on /odom', 'twist 1e9 m/s on /odomNoise',
         'reset with a NaN orientation on /odom', 'reset with a NaN orientation on /odomNoise',
         'NaN pose as the first /odom', 'NaN pose as the first /odomNoise',
         'MarkerArray 1e6 s ahead', 'PointArray 1e6 s ahead', 'zero stamp on /odom',
         'zero stamp on /odomNoise')
#: Attacks before the first message: name → (events, {counter: by how much it grows}).
FIRST = {
    'NaN pose as the first /odom': ([('odom', T0 - 0.01, (0.0, 0.0), (NAN, NAN, NAN))],
                                    {'noise_non_finite': 1}),
    'NaN pose as the first /odomNoise': ([('ekf_odom', T0 - 0.01, [0.0, 0.0, 0.0],
                                           (NAN, 0.0, 0.0))], {'odom_bad_origin': 1}),
}


def check_sane(runner):
    """The estimate is finite and its covariance symmetric PSD (AssertionError if not)."""
    pose, cov = runner.ekf.pose()
    assert np.all(np.isfinite(pose)) and np.all(np.isfinite(cov)), (pose, cov)
    assert np.allclose(cov, cov.T, atol=1e-12), cov
    assert np.linalg.eigvalsh(cov).min() >= -1e-12, np.linalg.eigvalsh(cov)
    P = runner.ekf.slam.get_P()
    assert np.all(np.isfinite(P)) and np.linalg.eigvalsh(0.5 * (P + P.T)).min() >= -1e-9


def run(world, events, inserted=None, first=(), check=None):
    """Feed ``events`` with ``inserted`` (``{index: [events]}``, each list fed just before
    ``events[index]``) and ``first`` before everything; ``check(runner, index)`` after each
    inserted list. Returns the runner."""
    runner = new_runner(world)
    inserted = inserted or {}
    for ev in first:
        feed(runner, ev)
    for i, ev in enumerate(events):
        if i in inserted:
            for bad in inserted[i]:
                feed(runner, bad)
            if check is not None:
                check(runner, i)
        feed(runner, ev)
    return runner


def final_error(runner, truth):
    """``(position error (m), yaw error (rad))`` of the final estimate."""
    pose, _ = runner.ekf.pose()
    return float(np.hypot(*(pose[:2] - truth[:2]))), abs(wrap_angle(pose[2] - truth[2]))


def measure_table(names=TABLE):
    """Rows ``(name, |final pose − clean final pose| (m, rad), counted (text), error clean
    (m), error attacked (m), seconds)``."""
    world, events, truth = seeded_events()
    clean = run(world, events)
    base = counters(clean)
    i = insertion_points(events)[len(insertion_points(events)) // 2]
    rows = []
    for name in names:
        t0 = time.time()
        if name in FIRST:
            evs, counts = FIRST[name]
            attacked = run(world, events, first=evs)
        else:
            make, counts = ATTACKS[name]
            attacked = run(world, events, {i: make(Context(events, i))})
        got = counters(attacked)
        diff = float(np.max(np.abs(attacked.ekf.pose()[0] - clean.ekf.pose()[0])))
        counted = ', '.join('%s +%d' % (k, got[k] - base[k]) for k in counts)
        rows.append((name, diff, counted,
                     final_error(clean, truth)[0], final_error(attacked, truth)[0],
                     time.time() - t0))
    return rows


def main():
    print('| one message | counted | final pose - clean run\'s | final error clean / attacked '
          '(m) | s |')
    print('|---|---|---|---|---|')
    names = TABLE + tuple(n for n in ATTACKS if n not in TABLE) if '--all' in sys.argv else TABLE
    for name, diff, counted, e0, e1, dt in measure_table(names):
        print('| %s | %s | %.1e | %.4f / %.4f | %.1f |' % (name, counted, diff, e0, e1, dt))


if __name__ == '__main__':
    main()
