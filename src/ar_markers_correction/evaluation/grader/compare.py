"""Comparing the student's numbers with the reference's: a failure names the first wrong
number, where it is (array index) and the expected value."""
import numpy as np

from ar_markers_correction.filters.angles import wrap_angle

#: Tolerances of the number comparisons.
RTOL = 1e-6
ATOL = 1e-9


class CheckFailure(Exception):
    """A check failed; the message is what the report prints."""


def _index_text(idx):
    return '[%s]' % ', '.join(str(int(i)) for i in idx)


def expect(what, got, expected, angles=(), initial=None, rtol=RTOL, atol=ATOL):
    """Raise :class:`CheckFailure` unless ``got`` equals ``expected`` (array, tolerances).

    ``angles``: indices of a 1-D vector compared modulo 2 pi.  ``initial``: the value before
    the call, to say "unchanged" when nothing happened.
    """
    exp = np.asarray(expected, dtype=float)
    if got is None:
        raise CheckFailure('%s is None, expected an array of shape %s (not implemented yet?)'
                           % (what, exp.shape))
    try:
        g = np.array(got, dtype=float)
    except (TypeError, ValueError):
        raise CheckFailure('%s is a %s, expected an array of shape %s'
                           % (what, type(got).__name__, exp.shape))
    unchanged = ''
    if initial is not None:
        ini = np.asarray(initial, dtype=float)
        if ini.shape == g.shape and np.array_equal(g, ini):
            unchanged = '; unchanged by the call (not implemented yet?)'
    if g.shape != exp.shape:
        hint = unchanged
        if g.size == exp.size:
            hint = ' (the right number of entries: reshape it, e.g. np.array(...).reshape(%s))' % (
                exp.shape,)
        raise CheckFailure('%s has shape %s, expected %s%s' % (what, g.shape, exp.shape, hint))
    diff = g - exp
    if len(angles) and diff.ndim == 1:
        diff[list(angles)] = wrap_angle(diff[list(angles)])
    bad = ~(np.abs(diff) <= atol + rtol * np.abs(exp))
    if not bad.any():
        return
    idx = tuple(np.argwhere(bad)[0])
    msg = '%s%s = %.6g, expected %.6g' % (what, _index_text(idx), g[idx], exp[idx])
    if bad.sum() > 1:
        msg += ' (%d of %d entries wrong)' % (bad.sum(), bad.size)
    raise CheckFailure(msg + unchanged)


def accepted(value, what):
    """``value`` of an update / compatibilityTest as a bool; None is an error."""
    if value is None:
        raise CheckFailure('%s returned None; return True or False' % what)
    return bool(getattr(value, 'accepted', value))
