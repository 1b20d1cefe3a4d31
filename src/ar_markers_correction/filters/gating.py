"""Chi-square gating: the quantile function and the decision record.

The EKF's ``compatibilityTest`` accepts an innovation ``z`` with covariance
``Z`` when its squared Mahalanobis distance is below a chi-square quantile
(thesis section 8.5.4.1):

.. math:: d^2 = z^T Z^{-1} z < M^2 = \\chi^2_{m}(p)

where ``m = len(z)`` and ``p`` is the gate probability (0.99 gives 9.210 for
two degrees of freedom).  :func:`chi2_threshold` computes ``M^2`` with the
standard library only (no scipy): closed form for two degrees of freedom,
otherwise by inverting the regularized lower incomplete gamma function.
"""
import collections
import functools
import math

#: Outcome of one Kalman update.  ``accepted`` is True when the state was
#: corrected; ``mahalanobis_sq`` is ``z^T Z^-1 z`` (nan when it could not be
#: computed); ``threshold`` is the chi-square quantile it was compared with
#: (``inf`` when the filter has no gate); ``dof`` is ``len(z)``; ``reason`` is
#: one of ``'accepted'``, ``'gated'`` (failed the chi-square test),
#: ``'non_finite'`` (input or result not finite) or ``'singular'`` (``Z`` not
#: positive definite).
GateDecision = collections.namedtuple(
    'GateDecision', ['accepted', 'mahalanobis_sq', 'threshold', 'dof', 'reason'])

_EPS = 1e-15           # relative accuracy of the incomplete-gamma evaluation
_TINY = 1e-300         # Lentz's guard against division by zero
_MAX_TERMS = 100000    # hard cap on series / continued-fraction terms
_MAX_ROOT_ITER = 300   # hard cap on the safeguarded Newton iterations
_ROOT_RTOL = 1e-13     # relative width at which the root bracket is accepted


def _gamma_series(a, x):
    """Regularized lower incomplete gamma ``P(a, x)`` by its power series.

    .. math:: P(a, x) = \\frac{e^{-x} x^a}{\\Gamma(a)}
              \\sum_{n \\ge 0} \\frac{x^n}{a (a+1) \\cdots (a+n)}

    Converges quickly for ``x < a + 1``.
    """
    term = 1.0 / a
    total = term
    ap = a
    for _ in range(_MAX_TERMS):
        ap += 1.0
        term *= x / ap
        total += term
        if abs(term) < abs(total) * _EPS:
            break
    return total * math.exp(-x + a * math.log(x) - math.lgamma(a))


def _gamma_cont_fraction(a, x):
    """Regularized upper incomplete gamma ``Q(a, x) = 1 - P(a, x)``.

    Continued fraction (modified Lentz), converges quickly for ``x >= a + 1``:

    .. math:: Q(a, x) = \\frac{e^{-x} x^a}{\\Gamma(a)}
              \\cfrac{1}{x + 1 - a - \\cfrac{1 (1 - a)}{x + 3 - a - \\cdots}}
    """
    b = x + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, _MAX_TERMS):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        if abs(d) < _TINY:
            d = _TINY
        c = b + an / c
        if abs(c) < _TINY:
            c = _TINY
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return h * math.exp(-x + a * math.log(x) - math.lgamma(a))


def chi2_cdf(q, dof):
    """Chi-square cumulative distribution function.

    .. math:: F(q; k) = P\\left(\\tfrac{k}{2}, \\tfrac{q}{2}\\right)

    with ``P`` the regularized lower incomplete gamma function.

    Parameters
    ----------
    q : float
        Quantile (``q <= 0`` gives 0).
    dof : float
        Degrees of freedom ``k > 0``.

    Returns
    -------
    float
        ``Pr[X <= q]`` for ``X ~ chi2(k)``.
    """
    if q <= 0.0:
        return 0.0
    a = 0.5 * dof
    x = 0.5 * q
    if x < a + 1.0:
        return _gamma_series(a, x)
    return 1.0 - _gamma_cont_fraction(a, x)


def _chi2_pdf(q, dof):
    """Chi-square density ``q^(k/2-1) e^(-q/2) / (2^(k/2) Gamma(k/2))``."""
    a = 0.5 * dof
    return math.exp((a - 1.0) * math.log(q) - 0.5 * q
                    - a * math.log(2.0) - math.lgamma(a))


@functools.lru_cache(maxsize=256)
def chi2_threshold(probability, dof):
    """Chi-square quantile: the gate ``M^2`` with ``Pr[chi2(dof) < M^2] = p``.

    Two degrees of freedom have the closed form

    .. math:: M^2 = -2 \\ln(1 - p)

    Any other ``dof`` is found by solving ``P(dof/2, M^2/2) = p`` (see
    :func:`chi2_cdf`) with a Newton iteration on the chi-square density,
    safeguarded by bisection inside a bracket found by doubling.

    Parameters
    ----------
    probability : float
        Gate probability ``p``, strictly between 0 and 1 (e.g. 0.99).
    dof : int or float
        Degrees of freedom, ``> 0`` (the innovation's dimension).

    Returns
    -------
    float
        The quantile ``M^2`` (e.g. 9.2103 for ``p = 0.99, dof = 2``).

    Raises
    ------
    ValueError
        If ``probability`` is not in (0, 1) or ``dof`` is not positive.
    """
    p = float(probability)
    k = float(dof)
    if not (0.0 < p < 1.0):
        raise ValueError(
            'chi2_threshold: probability must be in (0, 1), got %r' % (probability,))
    if not (k > 0.0 and math.isfinite(k)):
        raise ValueError(
            'chi2_threshold: dof must be a positive number, got %r' % (dof,))
    if k == 2.0:
        return -2.0 * math.log1p(-p)
    return _chi2_quantile(p, k)


def _chi2_quantile(p, k):
    """Root of ``chi2_cdf(q, k) = p``: Newton on the density, safeguarded by bisection
    inside a bracket found by doubling."""
    lo, hi = 0.0, max(k, 1.0)
    while chi2_cdf(hi, k) < p:
        lo, hi = hi, 2.0 * hi
    q = 0.5 * (lo + hi)
    for _ in range(_MAX_ROOT_ITER):
        err = chi2_cdf(q, k) - p
        if err == 0.0:
            return q
        if err < 0.0:
            lo = q
        else:
            hi = q
        if hi - lo <= _ROOT_RTOL * hi:
            break
        pdf = _chi2_pdf(q, k)
        step = err / pdf if pdf > 0.0 else float('inf')
        q_new = q - step
        if not (lo < q_new < hi):
            q_new = 0.5 * (lo + hi)
        if abs(q_new - q) <= _ROOT_RTOL * q:
            q = q_new
            break
        q = q_new
    return q
