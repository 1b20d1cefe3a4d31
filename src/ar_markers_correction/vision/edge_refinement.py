"""Corners of a marker candidate from straight lines fitted to its outer black edge.

:func:`refine_quad` is the corner refinement ``'edges'`` of
:class:`vision.aruco_detection.ArucoMarkerDetector`: given a grey image (float32) and a
candidate quadrilateral within a fraction of a cell of a marker's outer black edge (black
border inside, lighter margin outside), it returns the corners where lines fitted to that edge
meet and the mean edge strength; when the edge is not found all around, the candidate itself
with score 0. It only looks at brightness profiles across the sides: the bits are read and
decoded by :mod:`vision.codebook`. Coordinates are px, pixel centres at integer coordinates.
"""
import math

import cv2
import numpy as np

__all__ = ['refine_quad']


def _line_intersection(p1, d1, p2, d2):
    """Intersection of the lines ``p1 + a d1`` and ``p2 + b d2`` (None when parallel)."""
    A = np.array([[d1[0], -d2[0]], [d1[1], -d2[1]]])
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    if abs(det) < 1e-9:
        return None
    a = ((p2[0] - p1[0]) * A[1, 1] - A[0, 1] * (p2[1] - p1[1])) / det
    return p1 + a * d1


def _half_rise(S, v, d, j):
    """Positions of the mid-level crossings of the rising runs of profiles ``v`` through ``j``.

    Row by row: the run is the stretch of rising samples around the steepest step ``j[r]``;
    the edge is where the profile crosses the middle of the run's foot and top values (linear
    interpolation): unbiased for a blurred or partially covered edge, unlike the arg-max of
    the derivative of a linearly interpolated profile, which is flat over a whole pixel.

    Parameters
    ----------
    S : ndarray (k, m)
        Sample positions of each profile, evenly spaced along a row.
    v : ndarray (k, m)
        Profiles.
    d : ndarray (k, m - 1)
        ``np.diff(v, axis=1)``.
    j : ndarray of int (k,)
        Steepest step of each row (``d[r, j[r]]`` the largest rise).

    Returns
    -------
    ndarray (k,) : the crossing of each row, in the units of ``S`` (meaningful for the rows
    whose rise ``d[r, j[r]]`` is positive).
    """
    k, m1 = d.shape
    cols = np.arange(m1)[None, :]
    flat = d <= 0.0
    # lo: one past the last non-rising step before j (0 when none); hi: the first
    # non-rising step after j (m - 1 when none)
    jj = j[:, None]
    lo = np.where(flat & (cols < jj), cols, -1).max(axis=1) + 1
    hi = np.where(flat & (cols > jj), cols, m1).min(axis=1)
    rows = np.arange(k)
    mid = 0.5 * (v[rows, lo] + v[rows, hi])
    vcols = np.arange(m1 + 1)[None, :]
    in_run = (vcols >= lo[:, None]) & (vcols <= hi[:, None]) & (v < mid[:, None])
    i = in_run.sum(axis=1)                   # np.searchsorted on each (rising) run
    i = np.minimum(np.maximum(i, 1), hi - lo)
    a = v[rows, lo + i - 1]
    b = v[rows, lo + i]
    rise = b - a
    frac = np.where(rise > 0.0, mid - a, 0.0) / np.where(rise > 0.0, rise, 1.0)
    return S[rows, lo + i - 1] + frac * (S[:, 1] - S[:, 0])


def refine_quad(gray, quad, cells, window=0.9, min_step=2.0):
    """Marker corners from straight lines fitted to its outer black edge.

    OpenCV's candidate for a marker can be the wrong square: the outer edge of a thin white
    margin against a darker background, or, on a large marker, a contour inside the black
    border left by a small adaptive-threshold window. Both lie within a fraction of a cell of
    the true edge. Along each side of ``quad`` this samples the image on the side's normal
    over ``±window`` cells and takes, on each profile, the steepest rise of brightness going
    outwards (black border inside, white margin outside; a grey-to-white rise has the other
    sign and is ignored), located at the rise's mid-level crossing; a line is fitted (total
    least squares) through those points, and the corners are the intersections of
    consecutive lines.

    Parameters
    ----------
    gray : ndarray of float32, (H, W)
    quad : ndarray, shape (4, 2)
        Candidate corners (any consistent order), px.
    cells : int
        Cells across the marker, black border included (7 for ``DICT_ARUCO_ORIGINAL``).
    window : float
        Search half-width, cells.
    min_step : float
        Smallest brightness rise (grey levels per 0.25 px) that counts as an edge.

    Returns
    -------
    (corners (4, 2), score) : the refined corners (``quad`` itself when a side finds too
    few edge points or a corner would move more than ``window`` cells) and the mean edge
    strength (grey levels per px; 0 when not refined).
    """
    quad = np.asarray(quad, dtype=float).reshape(4, 2)
    h, w = gray.shape[:2]
    lines = _edge_lines(gray, quad, cells, window, min_step)
    if lines is None:
        return quad, 0.0
    out = np.empty((4, 2))
    for i in range(4):
        p = _line_intersection(lines[i - 1][0], lines[i - 1][1], lines[i][0], lines[i][1])
        if p is None or not np.all(np.isfinite(p)):
            return quad, 0.0
        out[i] = p
    side = sum(math.hypot(*(quad[(i + 1) % 4] - quad[i])) for i in range(4)) / 4.0
    cell = side / float(cells)
    if np.max(np.hypot(*(out - quad).T)) > window * cell + 1.0:
        return quad, 0.0
    if np.any(out < -1.0) or np.any(out[:, 0] > w) or np.any(out[:, 1] > h):
        return quad, 0.0
    return out, float(np.mean([ln[2] for ln in lines]))


def _side_samples(quad, cells, window, step):
    """Where the profiles of the four sides of ``quad`` are sampled, one row per profile.

    Side ``i`` runs from corner ``i`` to ``i + 1``; its ``k`` profiles (side length / 1.5 px,
    6 .. 40) start at points evenly spread between 12 % and 88 % of the side and lie on the
    side's outward normal, sampled ``step`` px apart over ``±window`` cells (at least
    ±1.5 px). Rows of a side with fewer samples than the longest repeat their last sample.

    Returns
    -------
    ``(ks, pts (N, 2), normals (N, 2), S (N, m))`` or None
        Profiles per side, each row's base point, outward normal and sample offsets along
        it (px); None when a side is shorter than 4 px.
    """
    q = quad.tolist()
    cx = 0.25 * (q[0][0] + q[1][0] + q[2][0] + q[3][0])
    cy = 0.25 * (q[0][1] + q[1][1] + q[2][1] + q[3][1])
    geo, ks, lens = [], [], []
    for i in range(4):
        (ax, ay), (bx, by) = q[i], q[(i + 1) % 4]
        ux, uy = bx - ax, by - ay
        length = math.hypot(ux, uy)
        if length < 4.0:
            return None
        nx, ny = uy / length, -ux / length
        if nx * (0.5 * (ax + bx) - cx) + ny * (0.5 * (ay + by) - cy) < 0.0:
            nx, ny = -nx, -ny                 # outwards
        half = max(1.5, window * length / float(cells))
        ks.append(int(min(max(length / 1.5, 6), 40)))
        lens.append(int(math.ceil((2.0 * half + 1e-9) / step)))   # len(np.arange(...))
        geo.append((ax, ay, ux, uy, nx, ny, -half, ks[-1] - 1.0, lens[-1] - 1))
    side = np.repeat(np.arange(4), ks)
    R = np.array(geo)[side]
    first = np.repeat(np.cumsum([0] + ks[:-1]), ks)
    t = 0.12 + 0.76 * (np.arange(len(side)) - first) / R[:, 7]
    pts = R[:, 0:2] + t[:, None] * R[:, 2:4]
    cols = np.minimum(np.arange(max(lens))[None, :], R[:, 8:9])
    return ks, pts, R[:, 4:6], R[:, 6:7] + cols * step


def _edge_lines(gray, quad, cells, window, min_step, step=0.25):
    """The outer black edges of the four sides of a candidate (see :func:`refine_quad`).

    The profiles of all sides (:func:`_side_samples`) are sampled in one ``cv2.remap``
    (a repeated last sample is a flat stretch, which ends a rising run as the end of the
    profile does); on each, the steepest rise at its mid-level crossing
    (:func:`_half_rise`); per side, the total-least-squares line through those crossings.

    Returns
    -------
    list of 4 ``(point (2,), direction (2,), strength)`` or None
        Per side the line (its points' centroid and unit direction) and the mean rise of
        the profiles that found the edge (grey levels per px); None when a side is shorter
        than 4 px or fewer than ``max(3, profiles // 2)`` of its profiles rise by
        ``min_step`` or more.
    """
    sides = _side_samples(quad, cells, window, step)
    if sides is None:
        return None
    ks, pts, nrm, S = sides
    P = pts[:, None, :] + S[..., None] * nrm[:, None, :]
    vals = cv2.remap(gray, P[..., 0].astype(np.float32), P[..., 1].astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(float)
    d = np.diff(vals, axis=1)                 # rise between samples j and j + 1
    j = np.argmax(d, axis=1)
    dmax = d[np.arange(len(j)), j]
    e = pts + _half_rise(S, vals, d, j)[:, None] * nrm
    good = dmax >= min_step
    starts = np.cumsum([0] + ks[:-1])
    ref = pts[starts]                         # per side, near its points: sums stay small
    x = np.where(good, e[:, 0] - np.repeat(ref[:, 0], ks), 0.0)
    y = np.where(good, e[:, 1] - np.repeat(ref[:, 1], ks), 0.0)
    sums = np.add.reduceat(np.stack([good.astype(float), x, y, x * x, y * y, x * y,
                                     np.where(good, dmax, 0.0)], axis=1), starts, axis=0)
    lines = []
    for i in range(4):
        n, sx, sy, sxx, syy, sxy, sd = sums[i].tolist()
        if n < max(3, ks[i] // 2):
            return None
        mx, my = sx / n, sy / n
        cxx, cyy, cxy = sxx / n - mx * mx, syy / n - my * my, sxy / n - mx * my
        theta = 0.5 * math.atan2(2.0 * cxy, cxx - cyy)     # the principal axis
        lines.append((np.array([ref[i, 0] + mx, ref[i, 1] + my]),
                      np.array([math.cos(theta), math.sin(theta)]), sd / n / step))
    return lines
