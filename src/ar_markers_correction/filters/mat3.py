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
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = b
    return [a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7,
            a0 * b2 + a1 * b5 + a2 * b8,
            a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7,
            a3 * b2 + a4 * b5 + a5 * b8,
            a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7,
            a6 * b2 + a7 * b5 + a8 * b8]


def mul_t(a, b):
    """``a b^T``."""
    return [a[r] * b[c] + a[r + 1] * b[c + 1] + a[r + 2] * b[c + 2]
            for r in (0, 3, 6) for c in (0, 3, 6)]


def sandwich(a, m):
    """``a m a^T`` (row-major 9): the sums of ``mul_t(mul(a, m), a)``, written out."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = m
    t0 = a0 * m0 + a1 * m3 + a2 * m6
    t1 = a0 * m1 + a1 * m4 + a2 * m7
    t2 = a0 * m2 + a1 * m5 + a2 * m8
    t3 = a3 * m0 + a4 * m3 + a5 * m6
    t4 = a3 * m1 + a4 * m4 + a5 * m7
    t5 = a3 * m2 + a4 * m5 + a5 * m8
    t6 = a6 * m0 + a7 * m3 + a8 * m6
    t7 = a6 * m1 + a7 * m4 + a8 * m7
    t8 = a6 * m2 + a7 * m5 + a8 * m8
    return [t0 * a0 + t1 * a1 + t2 * a2,
            t0 * a3 + t1 * a4 + t2 * a5,
            t0 * a6 + t1 * a7 + t2 * a8,
            t3 * a0 + t4 * a1 + t5 * a2,
            t3 * a3 + t4 * a4 + t5 * a5,
            t3 * a6 + t4 * a7 + t5 * a8,
            t6 * a0 + t7 * a1 + t8 * a2,
            t6 * a3 + t7 * a4 + t8 * a5,
            t6 * a6 + t7 * a7 + t8 * a8]


def sandwich_shear(a, b, m):
    """``A m A^T`` for ``A = [[1, 0, a], [0, 1, b], [0, 0, 1]]`` (a pose Jacobian): the
    numbers of :func:`sandwich` with that ``A``, its products by 0 and 1 left out (the
    same for finite ``m``)."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = m
    t0, t1, t2 = m0 + a * m6, m1 + a * m7, m2 + a * m8
    t3, t4, t5 = m3 + b * m6, m4 + b * m7, m5 + b * m8
    return [t0 + t2 * a, t1 + t2 * b, t2,
            t3 + t5 * a, t4 + t5 * b, t5,
            m6 + m8 * a, m7 + m8 * b, m8]


def sandwich_rot(c, s, r, m):
    """``W m W^T`` for ``W = [[c, -s, 0], [s, c, 0], [0, 0, r]]`` (a rotation, scaled):
    the numbers of :func:`sandwich` with that ``W``, its products by 0 left out (the same
    for finite ``m``)."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = m
    t0, t1, t2 = c * m0 - s * m3, c * m1 - s * m4, c * m2 - s * m5
    t3, t4, t5 = s * m0 + c * m3, s * m1 + c * m4, s * m2 + c * m5
    t6, t7, t8 = r * m6, r * m7, r * m8
    return [t0 * c - t1 * s, t0 * s + t1 * c, t2 * r,
            t3 * c - t4 * s, t3 * s + t4 * c, t5 * r,
            t6 * c - t7 * s, t6 * s + t7 * c, t8 * r]


def symmetric_sum(s, u):
    """``(S + S^T) / 2`` of ``S = s + u`` (row-major 9, a tuple), as
    ``symmetrize(add(s, u))`` computes it."""
    s0, s1, s2, s3, s4, s5, s6, s7, s8 = s
    u0, u1, u2, u3, u4, u5, u6, u7, u8 = u
    d0, d1, d2 = s0 + u0, s1 + u1, s2 + u2
    d3, d4, d5 = s3 + u3, s4 + u4, s5 + u5
    d6, d7, d8 = s6 + u6, s7 + u7, s8 + u8
    e1, e2, e5 = 0.5 * (d1 + d3), 0.5 * (d2 + d6), 0.5 * (d5 + d7)
    return (0.5 * (d0 + d0), e1, e2, e1, 0.5 * (d4 + d4), e5, e2, e5, 0.5 * (d8 + d8))


def propagate(a, p, b, q):
    """``(S + S^T) / 2`` of ``S = a p a^T + b q b^T`` (row-major 9, a tuple): a filter's
    covariance step (prediction ``A P A^T + W Q W^T``, Joseph update ``(I - K) P (I - K)^T
    + K R K^T``); the numbers of ``symmetrize(add(sandwich(a, p), sandwich(b, q)))``."""
    return symmetric_sum(sandwich(a, p), sandwich(b, q))


def add(a, b):
    """``a + b`` (entrywise; also for vectors)."""
    return [x + y for x, y in zip(a, b)]


def symmetrize(m):
    """``(m + m^T) / 2``, as ``0.5 * (m + m.T)`` computes it."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = m
    e1, e2, e5 = 0.5 * (m1 + m3), 0.5 * (m2 + m6), 0.5 * (m5 + m7)
    return [0.5 * (m0 + m0), e1, e2, e1, 0.5 * (m4 + m4), e5, e2, e5, 0.5 * (m8 + m8)]


def apply(m, v):
    """``m v`` for a 3-vector ``v``."""
    v0, v1, v2 = v
    return [m[0] * v0 + m[1] * v1 + m[2] * v2, m[3] * v0 + m[4] * v1 + m[5] * v2,
            m[6] * v0 + m[7] * v1 + m[8] * v2]
