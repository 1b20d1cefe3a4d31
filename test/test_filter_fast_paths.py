"""The written-out steps of the package's 3-state filters against the generic EKF.

``TurtlebotVelocityEkf.prediction`` / ``update`` and ``VelocityIntegrator.prediction`` are
closed forms of :class:`filters.ekf.ExtendedKalmanFilter`'s generic steps with the classes'
own ``f, A, W, h, H``. Two copies of each filter, one stepped by the generic method
(``ExtendedKalmanFilter.prediction(f, ...)``), one by the class' own, are fed the same seeded
sequences: random twists, steps, process noises, measurements (some far outside the gate),
non-finite and non-positive-definite inputs; the states, covariances, the gate decisions and
the counters must agree (to rounding), every step. A subclass that overrides a model hook
takes the generic path. And ``filters.mat3`` against numpy.
"""
import numpy as np
import pytest

from ar_markers_correction.filters import mat3
from ar_markers_correction.filters.ekf import ExtendedKalmanFilter as Ekf
from ar_markers_correction.filters.integrator import VelocityIntegrator
from ar_markers_correction.filters.velocity_ekf import TurtlebotVelocityEkf


def random_spd(rng, scale):
    a = rng.normal(size=(3, 3))
    return a.dot(a.T) * scale + np.eye(3) * 1e-9


def same(a, b, tol=1e-12):
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=tol)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-12, atol=tol * 1e-3)
    assert a.counts == b.counts


def test_mat3_products_are_numpys():
    rng = np.random.default_rng(2)
    for _ in range(20):
        a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        v = rng.normal(size=3)
        fa, fb = a.ravel().tolist(), b.ravel().tolist()
        np.testing.assert_allclose(mat3.mul(fa, fb), a.dot(b).ravel(), atol=1e-14)
        np.testing.assert_allclose(mat3.mul_t(fa, fb), a.dot(b.T).ravel(), atol=1e-14)
        np.testing.assert_allclose(mat3.sandwich(fa, fb), a.dot(b).dot(a.T).ravel(), atol=1e-13)
        np.testing.assert_array_equal(mat3.symmetrize(fa), (0.5 * (a + a.T)).ravel())
        np.testing.assert_allclose(mat3.apply(fa, v.tolist()), a.dot(v), atol=1e-14)
        np.testing.assert_array_equal(mat3.add(fa, fb), (a + b).ravel())


def test_velocity_filter_steps_match_the_generic_ones():
    rng = np.random.default_rng(11)
    fast = TurtlebotVelocityEkf(np.zeros(3), np.eye(3) * 0.05, gate_probability=0.999)
    slow = TurtlebotVelocityEkf(np.zeros(3), np.eye(3) * 0.05, gate_probability=0.999)
    reasons = set()
    for k in range(600):
        dt = float(rng.uniform(0.0, 0.1))
        Q = random_spd(rng, 10.0 ** rng.uniform(-4, 0))
        if k % 97 == 5:
            Q[0, 0] = np.inf                                  # a refused prediction
        assert fast.prediction(dt, None, Q) == Ekf.prediction(slow, dt, None, Q)
        same(fast, slow)
        y = fast.x + rng.normal(size=3) * (0.02 if k % 3 else 2.0)   # some gated
        R = random_spd(rng, 10.0 ** rng.uniform(-6, -2))
        if k % 89 == 7:
            y[1] = np.nan                                     # non-finite
        if k % 83 == 11:
            R = -np.eye(3) * 10.0                             # Z not positive definite
        a, b = fast.update(y, R), Ekf.update(slow, y, R)
        assert (a.accepted, a.reason, a.dof) == (b.accepted, b.reason, b.dof)
        assert a.threshold == b.threshold
        if np.isfinite(b.mahalanobis_sq):
            assert a.mahalanobis_sq == pytest.approx(b.mahalanobis_sq, rel=1e-9)
        reasons.add(a.reason)
        same(fast, slow)
        assert fast.last_gate.reason == slow.last_gate.reason
    assert reasons == {'accepted', 'gated', 'non_finite', 'singular'}
    assert fast.counts['prediction_non_finite'] > 0
    with pytest.raises(ValueError):
        fast.prediction(-0.1, None, np.eye(3))
    with pytest.raises(ValueError):
        fast.prediction(0.1, None, np.eye(2))
    with pytest.raises(ValueError):
        fast.update(np.zeros(2), np.eye(3))


def test_integrator_prediction_matches_the_generic_one():
    rng = np.random.default_rng(12)
    fast, slow = VelocityIntegrator(), VelocityIntegrator()
    for k in range(800):
        dt = float(rng.uniform(0.0, 0.1))
        u = rng.normal(size=3) * [0.5, 0.05, 1.5]
        Q = random_spd(rng, 10.0 ** rng.uniform(-5, 1))
        if k % 101 == 3:
            u[2] = np.nan                                     # a refused prediction
        assert fast.prediction(dt, u, Q) == Ekf.prediction(slow, dt, u, Q)
        same(fast, slow, tol=1e-11)
        assert -np.pi <= fast.x[2] < np.pi
        if k % 200 == 150:
            fast.reset()
            slow.reset()
    assert fast.counts['prediction_non_finite'] > 0
    assert abs(slow.x[2]) > 0.1 or np.any(np.abs(slow.x[:2]) > 0.1)
    with pytest.raises(ValueError):
        fast.prediction(0.1, [1.0, 0.0], np.eye(3))
    with pytest.raises(ValueError):
        fast.prediction(0.1, [1.0, 0.0, 0.0], None)


class StudentIntegrator(VelocityIntegrator):
    """An own ``calculate_A`` (the thesis' A = I): the generic path must use it."""

    def calculate_A(self, inc_t=0.0, u=None):
        return np.eye(3)


class StudentVelocity(TurtlebotVelocityEkf):
    """An own ``calculate_H`` (twice the state): the generic update must use it."""

    def calculate_h(self, s=None):
        return 2.0 * self.x

    def calculate_H(self, s=None):
        return 2.0 * np.eye(3)


def test_a_subclass_with_its_own_hooks_takes_the_generic_path():
    u, Q = np.array([0.5, 0.0, 0.8]), np.eye(3) * 1e-3
    own, generic = StudentIntegrator(), StudentIntegrator()
    for _ in range(20):
        own.prediction(0.05, u, Q)
        Ekf.prediction(generic, 0.05, u, Q)
    np.testing.assert_array_equal(own.P, generic.P)
    base = VelocityIntegrator()
    for _ in range(20):
        base.prediction(0.05, u, Q)
    assert np.max(np.abs(base.P - own.P)) > 1e-6       # A = I is a different covariance
    v, w = StudentVelocity(np.zeros(3), np.eye(3)), StudentVelocity(np.zeros(3), np.eye(3))
    y, R = np.array([0.2, 0.0, 0.4]), np.eye(3) * 0.01
    v.update(y, R)
    Ekf.update(w, y, R)
    np.testing.assert_array_equal(v.x, w.x)
    np.testing.assert_allclose(v.x, np.array([0.2, 0.0, 0.4]) * 2.0 / 4.01, rtol=1e-12)


def test_propagate_is_the_sandwiches_and_numpys():
    rng = np.random.default_rng(5)
    for _ in range(50):
        a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        p, q = random_spd(rng, 1.0), random_spd(rng, 1e-3)
        fa, fb, fp, fq = [m.ravel().tolist() for m in (a, b, p, q)]
        got = mat3.propagate(fa, fp, fb, fq)
        # the same operations as the listed helpers: the same numbers, exactly
        assert list(got) == mat3.symmetrize(mat3.add(mat3.sandwich(fa, fp),
                                                     mat3.sandwich(fb, fq)))
        ref = a.dot(p).dot(a.T) + b.dot(q).dot(b.T)
        np.testing.assert_allclose(got, (0.5 * (ref + ref.T)).ravel(), rtol=1e-12,
                                   atol=1e-15)
        assert got[1] == got[3] and got[2] == got[6] and got[5] == got[7]


def numpy_integrator_step(x, P, t, u, Q):
    """The integrator's prediction written with numpy from the module docstring (an
    independent reference of the float code)."""
    vx, vy, w = u
    c, s = np.cos(x[2]), np.sin(x[2])
    B = np.array([[c * t, -s * t, 0.0], [s * t, c * t, 0.0], [0.0, 0.0, t]])
    A = np.array([[1.0, 0.0, -t * (s * vx + c * vy)], [0.0, 1.0, t * (c * vx - s * vy)],
                  [0.0, 0.0, 1.0]])
    W = B * (0.5 * t)
    x_new = x + B.dot(u)
    x_new[2] = (x_new[2] + np.pi) % (2 * np.pi) - np.pi
    P_new = A.dot(P).dot(A.T) + W.dot(Q).dot(W.T)
    return x_new, 0.5 * (P_new + P_new.T)


def test_integrator_floats_match_a_numpy_reference():
    rng = np.random.default_rng(31)
    integ = VelocityIntegrator()
    x, P = np.zeros(3), integ.get_P()
    for k in range(500):
        t = float(rng.uniform(0.0, 0.1))
        u = (rng.normal(size=3) * [0.5, 0.05, 1.5]).tolist()
        Q = random_spd(rng, 10.0 ** rng.uniform(-5, 1))
        assert integ.prediction_floats(t, u, tuple(Q.ravel().tolist()))
        x, P = numpy_integrator_step(x, P, t, np.array(u), Q)
        fx, fP = integ.floats()
        assert all(type(v) is float for v in fx + fP)
        np.testing.assert_allclose(fx, x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.reshape(fP, (3, 3)), P, rtol=1e-11, atol=1e-16)
    assert np.max(np.abs(x[:2])) > 0.1


def test_float_state_reads_writes_and_copies_as_plain_attributes():
    rng = np.random.default_rng(8)
    integ = VelocityIntegrator()
    Q = tuple((np.eye(3) * 1e-3).ravel().tolist())
    integ.prediction_floats(0.05, (0.4, 0.0, 0.6), Q)
    x_before = integ.get_x()
    copy_x = integ.get_x()
    copy_x[0] = 99.0                           # a copy: not the state
    np.testing.assert_array_equal(integ.get_x(), x_before)
    live = integ.x                             # the state itself: changed in place, seen
    live[0] = 7.0
    assert integ.floats()[0][0] == 7.0 and integ.get_x()[0] == 7.0
    integ.P[1, 1] = 0.25
    assert integ.floats()[1][4] == 0.25
    twin = VelocityIntegrator()
    twin.x, twin.P = integ.get_x(), integ.get_P()
    integ.prediction_floats(0.05, (0.4, 0.0, 0.6), Q)
    twin.prediction(0.05, np.array([0.4, 0.0, 0.6]), np.eye(3) * 1e-3)
    assert twin.floats() == integ.floats()    # the array API and the floats API agree
    from ar_markers_correction.core.rewind import clone
    c = clone(integ)
    assert type(c) is VelocityIntegrator and c.floats() == integ.floats()
    c.prediction_floats(0.05, (1.0, 0.0, 0.0), Q)
    c.counts['x'] += 1
    assert c.floats() != integ.floats() and 'x' not in integ.counts
    vel = TurtlebotVelocityEkf(np.zeros(3), np.eye(3) * 0.05)
    for _ in range(5):
        vel.prediction(0.02, None, np.eye(3) * float(rng.uniform(1, 100)))
        vel.update(rng.normal(size=3) * 0.1, np.eye(3) * 0.01)
    assert isinstance(vel.x, np.ndarray) and vel.P.shape == (3, 3)
    assert vel.floats() == (tuple(vel.x.tolist()), tuple(vel.P.ravel().tolist()))


def test_a_subclass_clone_is_deep():
    own = StudentIntegrator()
    own.notes = [[1.0]]
    c = own.clone()
    c.notes[0][0] = 2.0
    assert own.notes == [[1.0]] and type(c) is StudentIntegrator


def test_structured_sandwiches_are_the_generic_ones_exactly():
    """``sandwich_shear`` / ``sandwich_rot`` leave out the products by 0 and 1 of a pose
    Jacobian / a scaled rotation: for finite inputs the same numbers as ``sandwich``."""
    rng = np.random.default_rng(9)
    for _ in range(500):
        m = rng.normal(size=9).tolist()
        a, b, c, s, r = (rng.normal(size=5) * 10.0 ** rng.uniform(-3, 2, 5)).tolist()
        shear = (1.0, 0.0, a, 0.0, 1.0, b, 0.0, 0.0, 1.0)
        rot = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, r)
        assert mat3.sandwich_shear(a, b, m) == mat3.sandwich(shear, m)
        assert mat3.sandwich_rot(c, s, r, m) == mat3.sandwich(rot, m)
        q = rng.normal(size=9).tolist()
        assert mat3.symmetric_sum(mat3.sandwich_shear(a, b, m), mat3.sandwich_rot(c, s, r, q)) \
            == mat3.propagate(shear, m, rot, q)
