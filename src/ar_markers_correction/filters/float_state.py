"""The state of a 3-state filter held as Python floats between its written-out steps.

The velocity filter and the increment integrator step once or twice per odometry message;
their closed-form steps (:mod:`mat3`) compute in Python floats, and turning each result into
numpy arrays (and back for the next step) was a good part of their cost. :class:`FloatState`
keeps ``x`` (3 floats) and ``P`` (9, row-major) as tuples after such a step, and makes the
arrays only when someone reads :attr:`x` or :attr:`P`:

* reading ``x`` / ``P`` gives the filter's own array (as a plain attribute would: a change
  made in place through it is the filter's state), and from then on that array is the state
  (:meth:`FloatState.floats` reads it) until a step replaces it;
* assigning ``x`` / ``P`` (the generic steps of :class:`ekf.ExtendedKalmanFilter`, a
  student's code) stores the value as the state;
* :meth:`get_x` / :meth:`get_P` give copies without handing out the state.
"""
import numpy as np


def floats_of(filt):
    """``filt.floats()`` when ``filt`` is a :class:`FloatState` whose ``get_x`` / ``get_P``
    are :class:`FloatState`'s (what they would give, without arrays), else None (a
    student's subclass may change what they return: the caller uses them)."""
    cls = type(filt)
    if isinstance(filt, FloatState) and cls.get_x is FloatState.get_x \
            and cls.get_P is FloatState.get_P:
        return filt.floats()
    return None


_OWN_HOOKS = {}


def own_hooks(cls, base, hooks):
    """True when ``cls`` keeps every model hook named in ``hooks`` of ``base`` (the fast,
    written-out steps are then valid; a subclass' own hooks take the generic path of
    :class:`ekf.ExtendedKalmanFilter`). Cached per (class, base)."""
    key = (cls, base)
    own = _OWN_HOOKS.get(key)
    if own is None:
        own = _OWN_HOOKS[key] = all(getattr(cls, n) is getattr(base, n) for n in hooks)
    return own


def _as_floats(value):
    """A state array (any array_like) as a tuple of Python floats, row-major."""
    if type(value) is np.ndarray:
        return tuple(value.ravel().tolist())
    return tuple(np.asarray(value, dtype=float).ravel().tolist())


class FloatState(object):
    """Mixin (before :class:`ekf.ExtendedKalmanFilter` in the bases): ``x`` and ``P`` as
    properties over either arrays or tuples of floats (module docstring)."""

    _xa = _Pa = None        # the state as arrays (the caller's, after a read or an assignment)
    _xt = _Pt = None        # ... as tuples of floats, while there is no array

    @property
    def x(self):
        if self._xa is None:
            self._xa = np.array(self._xt)
        return self._xa

    @x.setter
    def x(self, value):
        self._xa, self._xt = value, None

    @property
    def P(self):
        if self._Pa is None:
            n = int(len(self._Pt) ** 0.5 + 0.5)
            self._Pa = np.array(self._Pt).reshape(n, n)
        return self._Pa

    @P.setter
    def P(self, value):
        self._Pa, self._Pt = value, None

    def floats(self):
        """``(x, P)``: tuples of floats (``P`` row-major)."""
        x = self._xt if self._xa is None else _as_floats(self._xa)
        P = self._Pt if self._Pa is None else _as_floats(self._Pa)
        return x, P

    def set_floats(self, x, P):
        """The state after a written-out step: ``x``, ``P`` (row-major) tuples of floats."""
        self._xt, self._Pt, self._xa, self._Pa = x, P, None, None

    def get_x(self):
        """A copy of the state vector."""
        return np.array(self._xt) if self._xa is None else np.copy(self._xa)

    def get_P(self):
        """A copy of the covariance."""
        if self._Pa is not None:
            return np.copy(self._Pa)
        n = int(len(self._Pt) ** 0.5 + 0.5)
        return np.array(self._Pt).reshape(n, n)
