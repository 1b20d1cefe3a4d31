"""Corners of a marker candidate from straight lines fitted to its outer black edge.

:func:`refine_quad` is the corner refinement ``'edges'`` of
:class:`vision.aruco_detection.ArucoMarkerDetector`: given a grey image (float32) and a
candidate quadrilateral within a fraction of a cell of a marker's outer black edge (black
border inside, lighter margin outside), it returns the corners where lines fitted to that edge
meet and the mean edge strength; when the edge is not found all around, the candidate itself
with score 0. It only looks at brightness profiles across the sides: the bits are read and
decoded by :mod:`vision.codebook`. Coordinates are px, pixel centres at integer coordinates.
"""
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


def _half_rise(ss, v, d, j):
    """Position of the mid-level crossing of the rising run of profile ``v`` through ``j``.

    The run is the stretch of rising samples around the steepest step ``j``; the edge is
    where the profile crosses the middle of the run's foot and top values (linear
    interpolation): unbiased for a blurred or partially covered edge, unlike the arg-max of
    the derivative of a linearly interpolated profile, which is flat over a whole pixel.
    """
    lo = j
    while lo > 0 and d[lo - 1] > 0.0:
        lo -= 1
    hi = j + 1
    while hi < len(v) - 1 and d[hi] > 0.0:
        hi += 1
    mid = 0.5 * (v[lo] + v[hi])
    run = v[lo:hi + 1]
    i = int(np.searchsorted(run, mid))        # run is increasing
    i = min(max(i, 1), len(run) - 1)
    a, b = run[i - 1], run[i]
    frac = 0.0 if b <= a else (mid - a) / (b - a)
    return ss[lo + i - 1] + frac * (ss[1] - ss[0])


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
    centre = quad.mean(axis=0)
    h, w = gray.shape[:2]
    lines, strengths = [], []
    side = np.mean([np.hypot(*(quad[(i + 1) % 4] - quad[i])) for i in range(4)])
    cell = side / float(cells)
    for i in range(4):
        fit = _edge_line(gray, quad[i], quad[(i + 1) % 4], centre, cells, window, min_step)
        if fit is None:
            return quad, 0.0
        lines.append(fit[0])
        strengths.append(fit[1])
    out = np.empty((4, 2))
    for i in range(4):
        p = _line_intersection(lines[i - 1][0], lines[i - 1][1], lines[i][0], lines[i][1])
        if p is None or not np.all(np.isfinite(p)):
            return quad, 0.0
        out[i] = p
    if np.max(np.hypot(*(out - quad).T)) > window * cell + 1.0:
        return quad, 0.0
    if np.any(out < -1.0) or np.any(out[:, 0] > w) or np.any(out[:, 1] > h):
        return quad, 0.0
    return out, float(np.mean(strengths))


def _edge_line(gray, a, b, centre, cells, window, min_step, step=0.25):
    """The outer black edge along the side ``a → b`` of a candidate (see :func:`refine_quad`).

    Profiles on the side's outward normal, ``step`` px apart over ``±window`` cells; on each,
    the steepest rise at its mid-level crossing (:func:`_half_rise`).

    Returns
    -------
    ((point (2,), direction (2,)), strength) or None
        The total-least-squares line through the edge points and the mean rise of the
        profiles that found one (grey levels per px); None when the side is shorter than 4 px
        or fewer than ``max(3, profiles // 2)`` profiles rise by ``min_step`` or more.
    """
    length = float(np.hypot(*(b - a)))
    if length < 4.0:
        return None
    u = (b - a) / length
    n = np.array([u[1], -u[0]])
    if np.dot(n, 0.5 * (a + b) - centre) < 0.0:
        n = -n                                # outwards
    half = max(1.5, window * length / float(cells))
    k = int(np.clip(length / 1.5, 6, 40))
    ts = np.linspace(0.12, 0.88, k)
    ss = np.arange(-half, half + 1e-9, step)
    pts = a[None, :] + ts[:, None] * (b - a)[None, :]
    P = pts[:, None, :] + ss[None, :, None] * n[None, None, :]
    mx = P[..., 0].astype(np.float32)
    my = P[..., 1].astype(np.float32)
    vals = cv2.remap(gray, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    vals = vals.astype(float)
    d = np.diff(vals, axis=1)                 # rise between ss[j] and ss[j + 1]
    j = np.argmax(d, axis=1)
    dmax = d[np.arange(k), j]
    s_edge = np.empty(k)
    for r in range(k):
        s_edge[r] = _half_rise(ss, vals[r], d[r], int(j[r]))
    good = dmax >= min_step
    if good.sum() < max(3, k // 2):
        return None
    e = pts[good] + s_edge[good, None] * n[None, :]
    m = e.mean(axis=0)
    _, _, vt = np.linalg.svd(e - m)
    return (m, vt[0]), float(np.mean(dmax[good])) / step
