"""core.motion_model directly: the three process-noise strategies against their closed forms
(W Q Wᵀ = B R Bᵀ for ``twist``), the order of update and integration of the two TWIST_HOLD
strategies (a fake velocity filter records the calls), MotionModel's wiring of the filters,
and integrate_piece against the integrator's prediction written out by hand."""
import math

import numpy as np
import pytest

from ar_markers_correction.core import motion_model
from ar_markers_correction.core.motion_model import (TWIST_HOLD, MotionModel, ThesisNoise,
                                                     TwistNoise, VelocityNoise)
from ar_markers_correction.filters import TurtlebotVelocityEkf, VelocityIntegrator


def _params(**kw):
    return motion_model.OPTIONS.merge(kw)


def _B(psi, dt):
    """df/du of the increment integration, written out."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c * dt, -s * dt, 0.0], [s * dt, c * dt, 0.0], [0.0, 0.0, dt]])


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _euler(pieces, x=None):
    """x ← x + B(ψ) v dt piece by piece (the integrator's mean), written out."""
    x = np.zeros(3) if x is None else np.array(x, dtype=float)
    for a, b, v in pieces:
        dt = b - a
        c, s = math.cos(x[2]), math.sin(x[2])
        x = np.array([x[0] + (c * v[0] - s * v[1]) * dt, x[1] + (s * v[0] + c * v[1]) * dt,
                      _wrap(x[2] + v[2] * dt)])
    return x


def _compose(p, q):
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([p[0] + c * q[0] - s * q[1], p[1] + s * q[0] + c * q[1], _wrap(p[2] + q[2])])


class FakeVelocity(object):
    """A velocity filter that appends its calls to the class' ``log``."""

    log = None

    def __init__(self, x, P):
        self.x = np.array(x, dtype=float)
        self.P = np.array(P, dtype=float)
        self.log.append(('init', self.x.copy(), self.P.copy()))

    def prediction(self, dt, u, Q):
        self.log.append(('prediction', dt, u, np.array(Q)))

    def update(self, y, R):
        self.log.append(('update', np.array(y), np.array(R)))
        self.x = np.array(y, dtype=float)

    def get_x(self):
        return self.x.copy()

    def get_P(self):
        return self.P.copy()


def _fake_model(**kw):
    log = []
    cls = type('Recording', (FakeVelocity,), {'log': log})
    return MotionModel(_params(**kw), cls, VelocityIntegrator), log


# -- process noise of a piece ----------------------------------------------------------------
def test_twist_noise_q_is_r_times_two_over_dt_squared():
    R = [0.0049, 1e-4, 0.0036]
    noise = TwistNoise(_params(velocity_R=R), None)
    for dt in (0.01, 0.02, 0.1):
        np.testing.assert_allclose(noise.Q(np.zeros(3), dt, None),
                                   np.diag(R) * 4.0 / dt ** 2, rtol=1e-15)
    assert noise.extra() is None


def test_twist_noise_through_w_is_the_measured_twist_covariance_through_b():
    # W Q Wᵀ = B R Bᵀ with W = B dt/2, at any heading
    rng = np.random.default_rng(1)
    for _ in range(20):
        R = rng.uniform(1e-5, 1e-2, size=3)
        dt = rng.uniform(0.005, 0.1)
        B = _B(rng.uniform(-math.pi, math.pi), dt)
        W = B * dt / 2.0
        Q = TwistNoise(_params(velocity_R=list(R)), None).Q(rng.normal(size=3), dt, None)
        np.testing.assert_allclose(W.dot(Q).dot(W.T), B.dot(np.diag(R)).dot(B.T),
                                   rtol=1e-12, atol=1e-20)


def test_thesis_noise_q_is_the_diagonal_of_the_current_velocity_covariance():
    vel = FakeVelocity.__new__(FakeVelocity)
    vel.P = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.02], [0.0, 0.02, 0.16]])
    noise = ThesisNoise(_params(), lambda: vel)
    np.testing.assert_array_equal(noise.Q(np.zeros(3), 0.02, None), np.diag([0.04, 0.09, 0.16]))
    vel.P = np.eye(3) * 0.5             # the filter moved on: Q follows it
    np.testing.assert_array_equal(noise.Q(np.zeros(3), 0.02, None), np.eye(3) * 0.5)


def test_thesis_noise_extra_records_the_diagonal_and_q_of_a_recorded_extra_uses_it():
    vel = FakeVelocity.__new__(FakeVelocity)
    vel.P = np.diag([0.04, 0.09, 0.16])
    noise = ThesisNoise(_params(), lambda: vel)
    extra = noise.extra()
    np.testing.assert_array_equal(extra, [0.04, 0.09, 0.16])
    vel.P[:] = 7.0                      # a later filter state changes neither
    np.testing.assert_array_equal(extra, [0.04, 0.09, 0.16])
    np.testing.assert_array_equal(noise.Q(np.zeros(3), 0.05, extra), np.diag([0.04, 0.09, 0.16]))


def test_velocity_noise_sigma_is_linear_in_abs_vx_and_abs_w_plus_a_constant():
    noise = VelocityNoise(_params(twist_sigma_linear=[0.1, 0.05, 0.2],
                                  twist_sigma_constant=[0.01, 0.002, 0.03]), None)
    np.testing.assert_allclose(noise.sigma([-0.5, 0.3, 0.4]),
                               [0.1 * 0.5 + 0.01, 0.05 * 0.5 + 0.002, 0.2 * 0.4 + 0.03],
                               rtol=1e-15)
    # vy does not enter
    np.testing.assert_array_equal(noise.sigma([0.5, 9.0, -0.4]), noise.sigma([0.5, 0.0, 0.4]))


def test_velocity_noise_sigma_at_rest_is_the_constant():
    noise = VelocityNoise(_params(), None)
    np.testing.assert_array_equal(noise.sigma([0.0, 0.0, 0.0]), [0.07, 0.01, 0.06])


def test_velocity_noise_q_is_sigma_squared_times_four_tau_over_dt_cubed():
    noise = VelocityNoise(_params(twist_sigma_linear=[0.1, 0.1, 0.1], twist_noise_averaging=0.5),
                          None)
    v = np.array([0.3, 0.0, -0.2])
    sig = np.array([0.1 * 0.3 + 0.07, 0.1 * 0.3 + 0.01, 0.1 * 0.2 + 0.06])
    for dt in (0.01, 0.04):
        np.testing.assert_allclose(noise.Q(v, dt, None), np.diag(sig ** 2) * 4 * 0.5 / dt ** 3,
                                   rtol=1e-14)
    assert noise.extra() is None


def test_velocity_noise_through_w_is_b_sigma_squared_bt_times_tau_over_dt():
    rng = np.random.default_rng(2)
    for _ in range(20):
        tau = rng.uniform(0.1, 2.0)
        noise = VelocityNoise(_params(twist_sigma_linear=list(rng.uniform(0, 0.2, size=3)),
                                      twist_noise_averaging=tau), None)
        v = rng.normal(size=3) * 0.3
        dt = rng.uniform(0.005, 0.1)
        B = _B(rng.uniform(-math.pi, math.pi), dt)
        W = B * dt / 2.0
        S = np.diag(noise.sigma(v) ** 2)
        np.testing.assert_allclose(W.dot(noise.Q(v, dt, None)).dot(W.T),
                                   B.dot(S).dot(B.T) * tau / dt, rtol=1e-12, atol=1e-20)


@pytest.mark.parametrize('name, cls', [('twist', TwistNoise), ('thesis', ThesisNoise),
                                       ('velocity', VelocityNoise)])
def test_motion_model_takes_the_noise_strategy_named_by_integrator_noise(name, cls):
    model = MotionModel(_params(integrator_noise=name), TurtlebotVelocityEkf, VelocityIntegrator)
    assert type(model.noise) is cls


def test_thesis_noise_of_a_motion_model_reads_its_current_velocity_filter():
    model = MotionModel(_params(integrator_noise='thesis', velocity_P0=0.3),
                        TurtlebotVelocityEkf, VelocityIntegrator)
    np.testing.assert_allclose(model.noise.extra(), [0.3, 0.3, 0.3])
    model.P0 = 0.7
    model.reset()                       # a new filter object: the strategy follows it
    np.testing.assert_allclose(model.noise.extra(), [0.7, 0.7, 0.7])


# -- velocity filter and twist hold ----------------------------------------------------------
def test_reset_builds_a_velocity_filter_at_rest_with_velocity_p0():
    model, log = _fake_model(velocity_P0=0.25)
    assert log[0][0] == 'init'
    np.testing.assert_array_equal(log[0][1], np.zeros(3))
    np.testing.assert_array_equal(log[0][2], np.eye(3) * 0.25)
    first = model.velocity
    model.reset()
    assert model.velocity is not first and len(log) == 2


def test_scaled_multiplies_each_component_by_odom_twist_scale():
    model, _ = _fake_model(odom_twist_scale=[1.1, 0.0, -2.0])
    np.testing.assert_allclose(model.scaled([0.2, 0.3, 0.5]), [0.22, 0.0, -1.0], rtol=1e-15)


def test_start_updates_the_velocity_filter_with_velocity_r_and_predicts_nothing():
    model, log = _fake_model(velocity_R=[0.01, 0.02, 0.03])
    del log[:]
    model.start(np.array([0.2, 0.0, 0.1]))
    assert [c[0] for c in log] == ['update']
    np.testing.assert_array_equal(log[0][1], [0.2, 0.0, 0.1])
    np.testing.assert_array_equal(log[0][2], np.diag([0.01, 0.02, 0.03]))


def test_hold_previous_updates_then_integrates():
    model, log = _fake_model(odom_twist_hold='previous')
    del log[:]
    model.step(0.02, np.array([0.3, 0.0, 0.1]), lambda: log.append(('integrate',)))
    assert [c[0] for c in log] == ['prediction', 'update', 'integrate']


def test_hold_next_integrates_then_updates():
    model, log = _fake_model(odom_twist_hold='next')
    del log[:]
    model.step(0.02, np.array([0.3, 0.0, 0.1]), lambda: log.append(('integrate',)))
    assert [c[0] for c in log] == ['prediction', 'integrate', 'update']


@pytest.mark.parametrize('hold, seen', [('previous', [0.3, 0.0, 0.1]), ('next', [0.1, 0.0, 0.0])])
def test_the_piece_integrated_in_a_step_carries_the_twist_of_the_hold(hold, seen):
    model, _ = _fake_model(odom_twist_hold=hold)
    model.start(np.array([0.1, 0.0, 0.0]))
    pieces = []
    model.step(0.02, np.array([0.3, 0.0, 0.1]), lambda: pieces.append(model.piece(0.0, 0.02)))
    np.testing.assert_array_equal(pieces[0][2], seen)


def test_twist_hold_table_functions_call_update_with_the_given_r():
    for name, order in (('previous', ['update', 'integrate']),
                        ('next', ['integrate', 'update'])):
        log = []
        vel = type('Recording', (FakeVelocity,), {'log': log})(np.zeros(3), np.eye(3))
        del log[:]
        TWIST_HOLD[name](vel, [1.0, 2.0, 3.0], np.eye(3) * 5.0,
                         lambda: log.append(('integrate',)))
        assert [c[0] for c in log] == order
        upd = [c for c in log if c[0] == 'update'][0]
        np.testing.assert_array_equal(upd[2], np.eye(3) * 5.0)


def test_step_predicts_over_dt_capped_at_max_dt_with_velocity_q():
    model, log = _fake_model(max_dt=0.1, velocity_Q=[1.0, 2.0, 3.0])
    del log[:]
    model.step(0.03, np.zeros(3), lambda: None)
    model.step(0.5, np.zeros(3), lambda: None)
    preds = [c for c in log if c[0] == 'prediction']
    assert [p[1] for p in preds] == [0.03, 0.1]
    assert preds[0][2] is None
    np.testing.assert_array_equal(preds[0][3], np.diag([1.0, 2.0, 3.0]))


def test_real_velocity_filter_follows_the_scalar_kalman_closed_form():
    # diagonal P0, Q, R: each axis is a scalar Kalman filter (W = dt I, H = I)
    P0, q, r = 0.05, np.array([100.0, 50.0, 20.0]), np.array([0.0049, 1e-4, 0.0036])
    model = MotionModel(_params(velocity_P0=P0, velocity_Q=list(q), velocity_R=list(r)),
                        TurtlebotVelocityEkf, VelocityIntegrator)
    z1, z2, dt = np.array([0.2, 0.01, 0.1]), np.array([0.25, -0.02, 0.05]), 0.02
    model.start(z1)
    K1 = P0 / (P0 + r)
    x1, P1 = K1 * z1, (1 - K1) * P0
    model.step(dt, z2, lambda: None)
    Pp = P1 + dt ** 2 * q
    K2 = Pp / (Pp + r)
    x, P = model.estimate()
    np.testing.assert_allclose(x, x1 + K2 * (z2 - x1), rtol=1e-12)
    np.testing.assert_allclose(P, np.diag((1 - K2) * Pp), rtol=1e-10, atol=1e-18)


def test_piece_is_start_end_filtered_twist_and_the_noise_extra():
    model = MotionModel(_params(integrator_noise='thesis', velocity_P0=0.2),
                        TurtlebotVelocityEkf, VelocityIntegrator)
    model.velocity.x = np.array([0.1, 0.2, 0.3])
    a, b, v, extra = model.piece(1.0, 1.02)
    assert (a, b) == (1.0, 1.02)
    np.testing.assert_array_equal(v, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(extra, [0.2, 0.2, 0.2])
    model.velocity.x[:] = 0.0           # the piece holds a copy
    np.testing.assert_array_equal(v, [0.1, 0.2, 0.3])


# -- integration -----------------------------------------------------------------------------
def test_new_integrator_is_at_zero_with_integrator_p0_and_a_fresh_object():
    model = MotionModel(_params(integrator_P0=3e-6), TurtlebotVelocityEkf, VelocityIntegrator)
    a, b = model.new_integrator(), model.new_integrator()
    assert a is not b
    np.testing.assert_array_equal(a.get_x(), np.zeros(3))
    np.testing.assert_array_equal(a.get_P(), np.eye(3) * 3e-6)
    a.P[0, 0] = 1.0
    assert b.P[0, 0] == 3e-6


def test_one_piece_from_a_fresh_integrator_matches_the_prediction_written_out():
    # x = 0: B = dt I, A = I + dt·[[0,0,-vy],[0,0,vx],[0,0,0]], W Q Wᵀ = dt² R for 'twist'
    R = np.array([0.0049, 1e-4, 0.0036])
    p0, scale = 1e-8, 2.5
    model = MotionModel(_params(velocity_R=list(R), integrator_P0=p0, integrator_Q_scale=scale),
                        TurtlebotVelocityEkf, VelocityIntegrator)
    v, dt = np.array([0.3, 0.05, 0.4]), 0.04
    integ = model.new_integrator()
    model.integrate_piece(integ, 2.0, 2.0 + dt, v)
    A = np.eye(3)
    A[0, 2], A[1, 2] = -dt * v[1], dt * v[0]
    np.testing.assert_allclose(integ.get_x(), v * dt, rtol=1e-12)
    np.testing.assert_allclose(integ.get_P(), A.dot(np.eye(3) * p0).dot(A.T)
                               + scale * dt ** 2 * np.diag(R), rtol=1e-9, atol=1e-22)


def test_integrate_piece_caps_the_piece_at_max_dt():
    model = MotionModel(_params(max_dt=0.1), TurtlebotVelocityEkf, VelocityIntegrator)
    v = np.array([0.2, 0.0, 0.5])
    long_, capped = model.new_integrator(), model.new_integrator()
    model.integrate_piece(long_, 0.0, 0.7, v)
    model.integrate_piece(capped, 0.0, 0.1, v)
    np.testing.assert_allclose(long_.get_x(), v * 0.1, rtol=1e-12)
    np.testing.assert_array_equal(long_.get_x(), capped.get_x())
    np.testing.assert_array_equal(long_.get_P(), capped.get_P())


def test_integrate_piece_of_no_duration_leaves_the_integrator_alone():
    class Refuses(object):
        def prediction(self, *args):
            raise AssertionError('an empty piece must not be integrated')

    model = MotionModel(_params(), TurtlebotVelocityEkf, VelocityIntegrator)
    model.integrate_piece(Refuses(), 1.0, 1.0, np.ones(3))
    model.integrate_piece(Refuses(), 1.0, 0.9, np.ones(3))


def test_integrate_piece_with_a_recorded_thesis_extra_uses_it_not_the_filter():
    model = MotionModel(_params(integrator_noise='thesis', velocity_P0=0.05, integrator_P0=0.0),
                        TurtlebotVelocityEkf, VelocityIntegrator)
    v, dt = np.zeros(3), 0.02                 # at rest: A = I, P = W diag(extra) Wᵀ
    extra = np.array([1e-2, 2e-2, 3e-2])
    integ = model.new_integrator()
    model.integrate_piece(integ, 0.0, dt, v, extra)
    np.testing.assert_allclose(integ.get_P(), np.diag(extra) * (dt * dt / 2) ** 2, rtol=1e-12)
    now = model.new_integrator()
    model.integrate_piece(now, 0.0, dt, v)    # extra None: the filter's 0.05
    np.testing.assert_allclose(now.get_P(), np.eye(3) * 0.05 * (dt * dt / 2) ** 2, rtol=1e-12)


def test_pieces_integrated_in_one_integrator_match_euler_written_out():
    rng = np.random.default_rng(3)
    model = MotionModel(_params(), TurtlebotVelocityEkf, VelocityIntegrator)
    t = np.cumsum(rng.uniform(0.01, 0.05, size=60))
    pieces = [(t[k], t[k + 1], rng.normal(size=3) * [0.3, 0.02, 0.8]) for k in range(59)]
    integ = model.new_integrator()
    for a, b, v in pieces:
        model.integrate_piece(integ, a, b, v)
    got, exp = integ.get_x(), _euler(pieces)
    np.testing.assert_allclose(got[:2], exp[:2], rtol=0, atol=1e-12)
    assert abs(_wrap(got[2] - exp[2])) < 1e-12


def test_split_at_a_piece_boundary_composes_exactly():
    # integrating [a, b] in one integrator = the increment of [a, s] ⊕ that of [s, b]
    rng = np.random.default_rng(4)
    model = MotionModel(_params(), TurtlebotVelocityEkf, VelocityIntegrator)
    for _ in range(10):
        t = np.cumsum(rng.uniform(0.01, 0.05, size=41))
        pieces = [(t[k], t[k + 1], rng.normal(size=3) * [0.3, 0.02, 1.0]) for k in range(40)]
        cut = int(rng.integers(1, 40))
        whole, first, second = (model.new_integrator() for _ in range(3))
        for k, (a, b, v) in enumerate(pieces):
            model.integrate_piece(whole, a, b, v)
            model.integrate_piece(first if k < cut else second, a, b, v)
        both = _compose(first.get_x(), second.get_x())
        np.testing.assert_allclose(both[:2], whole.get_x()[:2], rtol=0, atol=1e-12)
        assert abs(_wrap(both[2] - whole.get_x()[2])) < 1e-12


def test_split_inside_a_straight_piece_composes_exactly():
    # w = 0: the heading does not change within the piece, so splitting it changes nothing
    rng = np.random.default_rng(5)
    model = MotionModel(_params(), TurtlebotVelocityEkf, VelocityIntegrator)
    for _ in range(10):
        turn = rng.normal(size=3)              # some heading before the piece
        v = np.array([rng.normal() * 0.3, rng.normal() * 0.02, 0.0])
        s = rng.uniform(0.06, 0.09)
        whole, first, second = (model.new_integrator() for _ in range(3))
        for integ in (whole, first):
            model.integrate_piece(integ, 0.0, 0.05, turn)
        model.integrate_piece(whole, 0.05, 0.1, v)
        model.integrate_piece(first, 0.05, s, v)
        model.integrate_piece(second, s, 0.1, v)
        both = _compose(first.get_x(), second.get_x())
        np.testing.assert_allclose(both, whole.get_x(), rtol=0, atol=1e-12)


def test_estimate_is_the_velocity_filter_state_and_covariance():
    model = MotionModel(_params(velocity_P0=0.4), TurtlebotVelocityEkf, VelocityIntegrator)
    x, P = model.estimate()
    np.testing.assert_array_equal(x, np.zeros(3))
    np.testing.assert_array_equal(P, np.eye(3) * 0.4)
