"""3 x 3 matrix products in Python floats, for the filters' per-message steps.

A matrix is a row-major sequence of 9 floats. For the 3-state filters a product written out is
several times cheaper than numpy's call overhead; the sums are taken in index order (BLAS may
order or fuse them otherwise: the results agree to rounding).
"""

#: Row-major (i, j) -> (ij, ji) index pairs, for ``(M + M^T) / 2``.
SYM_PAIRS = tuple((3 * i + j, 3 * j + i) for i in range(3) for j in range(3))
#: The identity.
IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def mul(a, b):
    """``a b``."""
    return [a[r] * b[c] + a[r + 1] * b[c + 3] + a[r + 2] * b[c + 6]
            for r in (0, 3, 6) for c in (0, 1, 2)]


def mul_t(a, b):
    """``a b^T``."""
    return [a[r] * b[c] + a[r + 1] * b[c + 1] + a[r + 2] * b[c + 2]
            for r in (0, 3, 6) for c in (0, 3, 6)]


def sandwich(a, m):
    """``a m a^T``."""
    return mul_t(mul(a, m), a)


def add(a, b):
    """``a + b`` (entrywise; also for vectors)."""
    return [x + y for x, y in zip(a, b)]


def symmetrize(m):
    """``(m + m^T) / 2``, as ``0.5 * (m + m.T)`` computes it."""
    return [0.5 * (m[i] + m[j]) for i, j in SYM_PAIRS]


def apply(m, v):
    """``m v`` for a 3-vector ``v``."""
    return [m[r] * v[0] + m[r + 1] * v[1] + m[r + 2] * v[2] for r in (0, 3, 6)]
