"""Every check of the grader, registered in report order (:data:`CHECKS`).

A check is ``func(ctx)`` with a :class:`Context`: it returns None or a note when it passes and
raises :class:`~ar_markers_correction.evaluation.grader.compare.CheckFailure` (or any
exception of the student's code) when it fails.
"""
import copy
import math
import time
import traceback

import numpy as np

from ar_markers_correction.evaluation.grader.compare import CheckFailure, accepted, expect
from ar_markers_correction.evaluation.grader.load import (
    CLASS_NAMES, CheckTimeout, describe_exception)
from ar_markers_correction.evaluation.grader.probes import (
    innovation, jacobians_after_f_hint, joseph_hint, landmark_column_hint, probe_class,
    probe_h, slam_state, spd)
from ar_markers_correction.evaluation.grader.simulated_run import (
    practice_run, reference_run, run_filters)

#: The whole-run check passes when ATE <= RUN_ATE_FACTOR * reference ATE + RUN_ATE_MARGIN.
RUN_ATE_FACTOR = 1.2
RUN_ATE_MARGIN = 0.005          # m
#: ... and its mean pose NEES lies within RUN_NEES_FACTOR of the reference run's, both ways (a
#: filter can match the ATE with a wrong covariance: without K R K^T the NEES was 1.45 vs 1.08)
RUN_NEES_FACTOR = 1.25


class Context(object):
    """What every check gets: the classes, the seed, the run options."""

    def __init__(self, student, reference, seed, run_options, files=()):
        self.files = set(files)
        self.student = student
        self.reference = reference
        self.seed = seed
        self.run_options = run_options

    def cls(self, name):
        c = self.student.get(name)
        if c is None:
            raise CheckFailure('no class %s in the file' % name)
        return c

    def rng(self, key):
        # crc-free stable seed from the check's name: checks do not depend on their order
        h = sum((i + 1) * ord(ch) for i, ch in enumerate(key))
        return np.random.RandomState((self.seed * 1000003 + h) % (2 ** 31))


#: ``[(section, name, func), ...]``: every check, in report order (:func:`_check` adds them).
CHECKS = []


def _check(section, name):
    def deco(func):
        CHECKS.append((section, name, func))
        return func
    return deco


EKF = 'ExtendedKalmanFilter (on the grader\'s test model)'
VEL = 'TurtlebotVelocityEkf'
INT = 'VelocityIntegrator'
SLAM = 'TurtlebotEkfSlam'
RUN = 'Whole run'


def check_names():
    """``[(section, name), ...]`` of every check, in report order."""
    return [(sec, name) for sec, name, _ in CHECKS]


def _generic_pair(ctx, rng, gate_probability=None, angle=True):
    x = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-2.5, 2.5)])
    P = spd(rng, 3)
    mask = [False, False, True] if angle else None
    student = probe_class(ctx.cls('ExtendedKalmanFilter'))(x.copy(), P.copy(), mask,
                                                           gate_probability)
    reference = probe_class(ctx.reference['ExtendedKalmanFilter'])(x.copy(), P.copy(), mask,
                                                                   gate_probability)
    return student, reference, x, P


@_check(EKF, 'get_x / get_P')
def _check_get(ctx):
    s, _, x, P = _generic_pair(ctx, ctx.rng('get'))
    for name, value in (('get_x', x), ('get_P', P)):
        got = getattr(s, name)()
        expect('%s()' % name, got, value)
        got[...] = 99.0
        expect('%s() after changing the array it returned' % name, getattr(s, name)(), value)


@_check(EKF, 'prediction')
def _check_generic_prediction(ctx):
    rng = ctx.rng('generic prediction')
    s, r, x, P = _generic_pair(ctx, rng)
    t, Q = rng.uniform(0.1, 0.5), spd(rng, 2)
    u = np.array([rng.uniform(0.2, 1.0), rng.uniform(-1, 1)])
    before = copy.deepcopy(r)
    s.prediction(t, u.copy(), Q.copy())
    r.prediction(t, u.copy(), Q.copy())
    expect('x', s.x, r.x, angles=[2], initial=x)
    try:
        expect('P', s.P, r.P, initial=P)
    except CheckFailure as e:
        raise CheckFailure(str(e) + jacobians_after_f_hint(s.P, before, t, u, Q))


@_check(EKF, 'prediction wraps the angles of normalize_angle')
def _check_generic_wrap(ctx):
    rng = ctx.rng('generic wrap')
    s, r, _, _ = _generic_pair(ctx, rng)
    for f in (s, r):
        f.x[2] = math.pi - 0.05
    x = r.x.copy()
    u, Q = np.array([0.5, 1.0]), spd(rng, 2)
    s.prediction(0.2, u.copy(), Q.copy())
    r.prediction(0.2, u.copy(), Q.copy())
    expect('x', s.x, r.x, angles=[2], initial=x)
    got = float(np.asarray(s.x, dtype=float)[2])
    if not -math.pi <= got <= math.pi:
        raise CheckFailure('x[2] = %.6g after the prediction, expected %.6g: x[2] is flagged in '
                           'normalize_angle, wrap it to [-pi, pi) (wrap_angle)'
                           % (got, r.x[2]))


@_check(EKF, 'update')
def _check_generic_update(ctx):
    rng = ctx.rng('generic update')
    s, r, x, P = _generic_pair(ctx, rng)
    R = spd(rng, 2, 0.01)
    y = probe_h(r) + 0.05 * rng.randn(2)
    before = copy.deepcopy(r)
    got = s.update(y.copy(), R.copy())
    r.update(y.copy(), R.copy())
    expect('x', s.x, r.x, angles=[2], initial=x)
    try:
        expect('P', s.P, r.P, initial=P)
    except CheckFailure as e:
        raise CheckFailure(str(e) + joseph_hint(s.P, before, R))
    if not accepted(got, 'update'):
        raise CheckFailure('update applied the measurement but returned False')


@_check(EKF, 'compatibilityTest without a gate accepts everything')
def _check_generic_nogate(ctx):
    rng = ctx.rng('generic nogate')
    s, _, _, _ = _generic_pair(ctx, rng, gate_probability=None)
    Z = spd(rng, 2)
    if not accepted(s.compatibilityTest(innovation(rng, Z, 1.0e4), Z), 'compatibilityTest'):
        raise CheckFailure('with gate_probability None every innovation is compatible '
                           '(the velocity filter has no gate), got False')


def _hook_check(section, cname, hooks, make_state, args_of):
    """Register one check per hook: the student's and the reference's on the same state."""
    for hook in hooks:
        def run(ctx, hook=hook):
            rng = ctx.rng('%s.%s' % (cname, hook))
            state = make_state(rng)
            s = _construct(ctx.cls(cname), cname, state)
            r = _construct(ctx.reference[cname], cname, state)
            args = args_of(rng, hook, state)
            expected = getattr(r, hook)(*copy.deepcopy(args))
            got = getattr(s, hook)(*copy.deepcopy(args))
            try:
                expect('%s(...)' % hook, got, expected)
            except CheckFailure as e:
                raise CheckFailure(str(e) + _hook_hint(cname, hook, got, s, r, args))
        _check(section, hook)(run)


def _construct(cls, cname, state):
    x, P = state
    if cname == 'VelocityIntegrator':
        f = cls()
        f.x = np.array(x, dtype=float)
        f.P = np.array(P, dtype=float)
        return f
    return cls(np.array(x, dtype=float), np.array(P, dtype=float))


def _hook_hint(cname, hook, got, s, r, args):
    try:
        g = np.asarray(got, dtype=float)
        if cname == 'VelocityIntegrator' and hook == 'calculate_A' and np.allclose(g, np.eye(3)):
            return ('; A = I is the thesis\' simplification: B depends on dpsi, so '
                    'A[0, 2] = -t (sin(dpsi) vx + cos(dpsi) vy), A[1, 2] = t (cos(dpsi) vx - '
                    'sin(dpsi) vy)')
        if cname == 'VelocityIntegrator' and hook == 'calculate_f':
            alt = r.calculate_A(*args).dot(r.x) + r.calculate_B(*args).dot(args[1])
            if np.allclose(g, alt):
                return '; that is A x + B u: this model is f = x + B u'
        if cname == 'TurtlebotEkfSlam' and hook == 'calculate_H':
            return landmark_column_hint(g, r.calculate_H(*args))
        if cname == 'TurtlebotEkfSlam' and hook == 'calculate_A' and g.ndim == 2 \
                and g.shape[0] > 4 and g[-1, -2] == 1.0:
            return ('; the thesis prints the last row of A as "... 1 1", a typo: the landmark '
                    'block is the identity')
    except Exception:  # noqa: B902 - only a hint
        pass
    return ''


def _velocity_state(rng):
    return np.array([rng.uniform(-0.3, 0.5), rng.uniform(-0.05, 0.05), rng.uniform(-1, 1)]), \
        spd(rng, 3)


def _velocity_args(rng, hook, state):
    if hook in ('calculate_h', 'calculate_H'):
        return (None,)
    return (rng.uniform(0.01, 0.1), None)


def _integrator_state(rng):
    return np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)]), \
        spd(rng, 3, 0.001)


def _integrator_args(rng, hook, state):
    return (rng.uniform(0.01, 0.1),
            np.array([rng.uniform(0.1, 0.5), rng.uniform(-0.1, 0.1), rng.uniform(-1, 1)]))


def _slam_args(rng, hook, state):
    if hook in ('calculate_h', 'calculate_H'):
        return (1,)
    if hook in ('calculate_g', 'calculate_G_R', 'calculate_G_y'):
        return (np.array([rng.uniform(0.3, 3.0), rng.uniform(-1.5, 1.5)]),)
    return (0.0, np.array([rng.uniform(0.0, 0.3), rng.uniform(-0.05, 0.05),
                           rng.uniform(-0.5, 0.5)]))


_hook_check(VEL, 'TurtlebotVelocityEkf', ('calculate_f', 'calculate_A', 'calculate_B',
                                          'calculate_W', 'calculate_h', 'calculate_H'),
            _velocity_state, _velocity_args)


@_check(VEL, 'prediction + update (one odometry message)')
def _check_velocity_step(ctx):
    rng = ctx.rng('velocity step')
    state = _velocity_state(rng)
    s = _construct(ctx.cls(VEL), VEL, state)
    r = _construct(ctx.reference[VEL], VEL, state)
    t, Q, R = 0.02, np.diag([100.0, 100.0, 100.0]), np.diag([0.0049, 1e-4, 0.0036])
    y = state[0] + np.array([0.07, 0.01, 0.06]) * rng.randn(3)
    for f in (s, r):
        f.prediction(t, None, Q.copy())
        f.update(y.copy(), R.copy())
    expect('x', s.x, r.x, initial=state[0])
    expect('P', s.P, r.P, initial=state[1])


_hook_check(INT, 'VelocityIntegrator', ('calculate_f', 'calculate_A', 'calculate_B',
                                        'calculate_W'),
            _integrator_state, _integrator_args)


@_check(INT, 'prediction (five steps from a reset)')
def _check_integrator_steps(ctx):
    rng = ctx.rng('integrator steps')
    s, r = ctx.cls(INT)(), ctx.reference[INT]()
    for k in range(5):
        t = rng.uniform(0.01, 0.1)
        u = np.array([rng.uniform(0.1, 0.5), rng.uniform(-0.05, 0.05), rng.uniform(-1.5, 1.5)])
        Q = spd(rng, 3, 0.01)
        before = copy.deepcopy(r)
        x_before = np.array(s.x, dtype=float)
        s.prediction(t, u.copy(), Q.copy())
        r.prediction(t, u.copy(), Q.copy())
        try:
            expect('after step %d: x' % (k + 1), s.x, r.x, angles=[2], initial=x_before)
            expect('after step %d: P' % (k + 1), s.P, r.P)
        except CheckFailure as e:
            raise CheckFailure(str(e) + jacobians_after_f_hint(s.P, before, t, u, Q))


_hook_check(SLAM, 'TurtlebotEkfSlam', ('calculate_f', 'calculate_A', 'calculate_B',
                                       'calculate_W', 'calculate_h', 'calculate_H',
                                       'calculate_g', 'calculate_G_R', 'calculate_G_y'),
            slam_state, _slam_args)


def _slam_pair(ctx, rng):
    x, P = slam_state(rng)
    s = ctx.cls(SLAM)(x.copy(), P.copy())
    r = ctx.reference[SLAM](x.copy(), P.copy())
    s.gate_probability = r.gate_probability = 0.99      # as the pipeline sets it
    return s, r, x, P


@_check(SLAM, 'compatibilityTest accepts z^T Z^-1 z = 8.5 < 9.21 (99 %, 2 dof)')
def _check_slam_accept(ctx):
    rng = ctx.rng('slam accept')
    s, _, _, _ = _slam_pair(ctx, rng)
    Z = spd(rng, 2, 0.01)
    if not accepted(s.compatibilityTest(innovation(rng, Z, 8.5), Z), 'compatibilityTest'):
        raise CheckFailure('rejected an innovation with z^T Z^-1 z = 8.5; the 99 % gate of 2 '
                           'degrees of freedom is M^2 = 9.210')


@_check(SLAM, 'compatibilityTest rejects z^T Z^-1 z = 10 > 9.21 (99 %, 2 dof)')
def _check_slam_reject(ctx):
    rng = ctx.rng('slam reject')
    s, _, _, _ = _slam_pair(ctx, rng)
    Z = spd(rng, 2, 0.01)
    if accepted(s.compatibilityTest(innovation(rng, Z, 10.0), Z), 'compatibilityTest'):
        raise CheckFailure('accepted an innovation with z^T Z^-1 z = 10; the 99 % gate of 2 '
                           'degrees of freedom is M^2 = 9.210')


@_check(SLAM, 'prediction')
def _check_slam_prediction(ctx):
    rng = ctx.rng('slam prediction')
    s, r, x, P = _slam_pair(ctx, rng)
    u = np.array([rng.uniform(0.05, 0.3), rng.uniform(-0.05, 0.05), rng.uniform(-0.5, 0.5)])
    Q = spd(rng, 3, 0.001)
    before = copy.deepcopy(r)
    s.prediction(0.0, u.copy(), Q.copy())
    r.prediction(0.0, u.copy(), Q.copy())
    expect('x', s.x, r.x, angles=[2], initial=x)
    try:
        expect('P', s.P, r.P, initial=P)
    except CheckFailure as e:
        raise CheckFailure(str(e) + jacobians_after_f_hint(s.P, before, 0.0, u, Q))


@_check(SLAM, 'update (a compatible landmark)')
def _check_slam_update(ctx):
    rng = ctx.rng('slam update')
    s, r, x, P = _slam_pair(ctx, rng)
    R = np.diag([0.02, 0.03]) ** 2
    y = r.calculate_h(1) + 0.02 * rng.randn(2)
    before = copy.deepcopy(r)
    got = s.update(y.copy(), R.copy(), 1)
    r.update(y.copy(), R.copy(), 1)
    expect('x', s.x, r.x, angles=[2], initial=x)
    try:
        expect('P', s.P, r.P, initial=P)
    except CheckFailure as e:
        raise CheckFailure(str(e) + joseph_hint(s.P, before, R, 1))
    if not accepted(got, 'update'):
        raise CheckFailure('update applied the measurement but returned False')


@_check(SLAM, 'update wraps the robot angle')
def _check_slam_update_wrap(ctx):
    rng = ctx.rng('slam update wrap')
    s, r, _, _ = _slam_pair(ctx, rng)
    for f in (s, r):
        f.x[2] = math.pi - 0.002
    R = np.eye(2) * 1e-4
    turned = copy.deepcopy(r)
    turned.x[2] = math.pi + 0.04                 # the landmark as seen after a small left turn
    y = turned.calculate_h(1)
    s.update(y.copy(), R.copy(), 1)
    r.update(y.copy(), R.copy(), 1)
    expect('x', s.x, r.x, angles=[2])
    got = float(np.asarray(s.x, dtype=float)[2])
    if not -math.pi <= got <= math.pi:
        raise CheckFailure('x[2] = %.6g after the update, expected %.6g: the update x + K z can '
                           'push the angle past pi, wrap it again (wrap_angle)' % (got, r.x[2]))


@_check(SLAM, 'update (an incompatible landmark is rejected, x and P unchanged)')
def _check_slam_update_rejected(ctx):
    rng = ctx.rng('slam update rejected')
    s, r, x, P = _slam_pair(ctx, rng)
    R = np.eye(2) * 1e-4
    y = r.calculate_h(1) + np.array([1.5, -1.5])
    got = s.update(y.copy(), R.copy(), 1)
    expect('x', s.x, x)
    expect('P', s.P, P)
    if accepted(got, 'update'):
        raise CheckFailure('update returned True for a measurement 2 m off (z^T Z^-1 z >> 9.21)')


@_check(SLAM, 'state_augmentation')
def _check_slam_augmentation(ctx):
    rng = ctx.rng('slam augmentation')
    s, r, x, P = _slam_pair(ctx, rng)
    y_ = np.array([rng.uniform(0.5, 3.0), rng.uniform(-1.0, 1.0)])
    R = spd(rng, 2, 0.001)
    got = s.state_augmentation(y_.copy(), R.copy())
    want = r.state_augmentation(y_.copy(), R.copy())
    expect('x', s.x, r.x, angles=[2], initial=x)
    expect('P', s.P, r.P, initial=P)
    if got is None or not isinstance(got, (int, np.integer)) or int(got) != want:
        raise CheckFailure('returned %r, expected the index of the new landmark, %d '
                           '(self.num_landmarks - 1)' % (got, want))
    mask = np.asarray(getattr(s, 'normalize_angle', []), dtype=bool).reshape(-1)
    n = np.asarray(s.x).shape[0]
    if mask.shape[0] != n or mask[3:].any():
        raise CheckFailure('normalize_angle has %d entries for a state of %d: append two False '
                           'entries for the new landmark' % (mask.shape[0], n))


@_check(RUN, 'EKF-SLAM on the simulated run')
def _check_run(ctx):
    opts = ctx.run_options
    data = practice_run(opts['world'], opts['seed'], opts['duration'])
    ref = reference_run(data)
    deadline = time.time() + opts['timeout']
    try:
        res = run_filters(data, dict((n, ctx.cls(n)) for n in CLASS_NAMES[1:]), deadline=deadline)
    except (CheckFailure, CheckTimeout):
        raise
    except Exception as e:  # noqa: B902 - the student's classes broke the pipeline
        frames = traceback.extract_tb(e.__traceback__)
        where = ('' if frames and frames[-1].filename in ctx.files else
                 '; the pipeline got something it cannot use from your classes: fix the '
                 'failures above first')
        raise CheckFailure('raised ' + describe_exception(e, ctx.files) + where)
    limit = RUN_ATE_FACTOR * ref['ate'] + RUN_ATE_MARGIN
    got = res['ate']
    summary = ('ATE %.4f m, reference %.4f m (limit %.4f m); %d of %d landmarks mapped, '
               '%d updates (reference %d)' % (got, ref['ate'], limit, len(res['landmarks']),
                                              len(ref['landmarks']), res['counters']['updates'],
                                              ref['counters']['updates']))
    lo, hi = ref['nees'] / RUN_NEES_FACTOR, ref['nees'] * RUN_NEES_FACTOR
    summary += ('; pose NEES %.2f, reference %.2f (limits %.2f .. %.2f)'
                % (res['nees'], ref['nees'], lo, hi))
    if not got <= limit:     # also catches nan
        raise CheckFailure(summary)
    if not lo <= res['nees'] <= hi:
        raise CheckFailure(summary + ': the covariance does not match the errors (check the '
                           'covariance updates: Q, the Joseph form, augmentation)')
    return summary
