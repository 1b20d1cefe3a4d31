"""ROS-free ArUco detection and per-marker pose (numpy + OpenCV's ``cv2.aruco``).

Works with both generations of OpenCV's aruco API, chosen by feature, never by version
string:

* OpenCV 4.2 – 4.6 (Noetic has 4.2, Debian 12 4.6): module functions
  ``cv2.aruco.detectMarkers``, ``DetectorParameters_create``, ``drawMarker``;
* OpenCV 4.7+: the ``cv2.aruco.ArucoDetector`` class, ``DetectorParameters()``,
  ``generateImageMarker`` (``estimatePoseSingleMarkers`` is gone).

The pose of each marker comes from ``cv2.solvePnP`` on its four corners with
``SOLVEPNP_IPPE_SQUARE`` (the planar-square solver, OpenCV >= 4.1) when the build has it, else
``SOLVEPNP_ITERATIVE`` — the same call on every API, so the numbers do not depend on which
aruco API is present. The marker's object points are ArUco's convention (centre at the
origin, x right, y up, z out of the printed face, towards the camera)::

    top-left (-s/2, s/2, 0), top-right (s/2, s/2, 0),
    bottom-right (s/2, -s/2, 0), bottom-left (-s/2, -s/2, 0)

so ``tvec`` is the marker CENTRE in the camera optical frame (x right, y down, z forward,
metres) and ``rvec`` (Rodrigues) rotates marker coordinates into the optical frame.
``marker_size`` is the side of the black square (the printed 900 px of the thesis' tags, the
white border excluded).

Examples
--------
>>> det = ArucoMarkerDetector('DICT_ARUCO_ORIGINAL', 0.15, K)     # doctest: +SKIP
>>> result = det.detect(bgr_image)                                # doctest: +SKIP
>>> for marker_id, xyz in zip(result.ids, result.tvecs): ...      # doctest: +SKIP
>>> debug = draw_detections(bgr_image, result, K)                 # doctest: +SKIP
"""
import math

import cv2
import numpy as np

__all__ = [
    'DEFAULT_DICTIONARY', 'DEFAULT_MARKER_SIZE', 'CORNER_REFINEMENTS', 'ArucoApiError',
    'aruco_module', 'has_detector_class', 'get_dictionary', 'dictionary_name',
    'DEFAULT_MIN_MARKER_DISTANCE_RATE', 'detector_parameters', 'generate_marker_image',
    'refine_quad', 'marker_bits', 'read_bits', 'CodeBook', 'marker_object_points',
    'solve_marker_pose',
    'DetectionResult', 'ArucoMarkerDetector', 'draw_detections', 'rvec_to_matrix',
    'rvec_to_quaternion', 'matrix_to_quaternion', 'camera_matrix',
]

#: The thesis' dictionary (OpenCV's id 16, what its tag generator uses; SPEC "Detector input").
DEFAULT_DICTIONARY = 'DICT_ARUCO_ORIGINAL'
#: Side of the black marker square, m (SPEC: 0.15 m tags in the simulated world).
DEFAULT_MARKER_SIZE = 0.15
#: ``corner_refinement`` names accepted by :class:`ArucoMarkerDetector` -> cv2.aruco constant
#: (``'edges'``: OpenCV's corners unrefined, then :func:`refine_quad` and :class:`CodeBook`).
CORNER_REFINEMENTS = {
    'edges': 'CORNER_REFINE_NONE',
    'none': 'CORNER_REFINE_NONE',
    'subpix': 'CORNER_REFINE_SUBPIX',
    'contour': 'CORNER_REFINE_CONTOUR',
    'apriltag': 'CORNER_REFINE_APRILTAG',
}


class ArucoApiError(RuntimeError):
    """OpenCV has no aruco module, or not the call asked for (names what was looked for)."""


def aruco_module():
    """``cv2.aruco``, or ArucoApiError naming the missing package."""
    mod = getattr(cv2, 'aruco', None)
    if mod is None:
        raise ArucoApiError('this OpenCV (%s) has no cv2.aruco: install python3-opencv '
                            '(Debian/Ubuntu) or opencv-contrib-python' % cv2.__version__)
    return mod


def has_detector_class():
    """True on OpenCV 4.7+ (``cv2.aruco.ArucoDetector``), False on the 4.2 – 4.6 API."""
    return hasattr(aruco_module(), 'ArucoDetector')


def get_dictionary(dictionary=DEFAULT_DICTIONARY):
    """A predefined ArUco dictionary.

    Parameters
    ----------
    dictionary : str, int or cv2.aruco.Dictionary
        A name such as ``'DICT_ARUCO_ORIGINAL'`` (the ``DICT_`` prefix may be left out, any
        case), OpenCV's integer id (16 for ``DICT_ARUCO_ORIGINAL``), or a dictionary object,
        returned as it is.

    Raises
    ------
    ValueError
        For an unknown name or id (the message lists the known names).
    """
    aruco = aruco_module()
    if not isinstance(dictionary, (str, int, np.integer)) or isinstance(dictionary, bool):
        if hasattr(dictionary, 'bytesList'):
            return dictionary
        raise ValueError('ArUco dictionary: expected a name, an id or a Dictionary, got %r'
                         % (dictionary,))
    names = sorted(n for n in dir(aruco) if n.startswith('DICT_'))
    if isinstance(dictionary, str):
        key = dictionary.strip().upper()
        if not key.startswith('DICT_'):
            key = 'DICT_' + key
        if key not in names:
            raise ValueError('unknown ArUco dictionary %r; known: %s'
                             % (dictionary, ', '.join(names)))
        ident = int(getattr(aruco, key))
    else:
        ident = int(dictionary)
        if ident not in set(int(getattr(aruco, n)) for n in names):
            raise ValueError('unknown ArUco dictionary id %d; known: %s' % (ident, ', '.join(
                '%s=%d' % (n, int(getattr(aruco, n))) for n in names)))
    return aruco.getPredefinedDictionary(ident)


def dictionary_name(ident):
    """Name of OpenCV's predefined dictionary ``ident`` (e.g. 16 -> 'DICT_ARUCO_ORIGINAL')."""
    aruco = aruco_module()
    for n in sorted(dir(aruco)):
        if n.startswith('DICT_') and int(getattr(aruco, n)) == int(ident):
            return n
    raise ValueError('unknown ArUco dictionary id %r' % (ident,))


#: Default of ``min_marker_distance_rate`` (OpenCV's ``minMarkerDistanceRate`` is 0.05).
DEFAULT_MIN_MARKER_DISTANCE_RATE = 0.01


def detector_parameters(corner_refinement='edges',
                        min_marker_distance_rate=DEFAULT_MIN_MARKER_DISTANCE_RATE):
    """``cv2.aruco`` detector parameters on either API, with the corner refinement asked for.

    Parameters
    ----------
    corner_refinement : str
        One of :data:`CORNER_REFINEMENTS`; the OpenCV method is set (``'edges'`` is done
        afterwards by :class:`ArucoMarkerDetector`, so OpenCV's is off for it).
    min_marker_distance_rate : float
        OpenCV's ``minMarkerDistanceRate``: two candidates whose corners are closer than this
        fraction of the perimeter count as one. The thesis' tags have a white margin of only
        50/900 of the side: on a darker background the margin's outer edge is a second
        square 0.02 perimeters away from the marker's, and with OpenCV's default 0.05 the
        4.2 – 4.6 detector keeps that one, which does not decode: the marker is lost. 0.01
        keeps both; :class:`ArucoMarkerDetector` resolves the duplicates.
    """
    aruco = aruco_module()
    if corner_refinement not in CORNER_REFINEMENTS:
        raise ValueError('corner_refinement %r: expected one of %s'
                         % (corner_refinement, ', '.join(sorted(CORNER_REFINEMENTS))))
    create = getattr(aruco, 'DetectorParameters_create', None)
    params = create() if create is not None else aruco.DetectorParameters()
    const = getattr(aruco, CORNER_REFINEMENTS[corner_refinement], None)
    if const is None:
        raise ArucoApiError('this OpenCV (%s) has no cv2.aruco.%s'
                            % (cv2.__version__, CORNER_REFINEMENTS[corner_refinement]))
    params.cornerRefinementMethod = int(const)
    rate = float(min_marker_distance_rate)
    if not 0.0 <= rate < 1.0:
        raise ValueError('min_marker_distance_rate %r: expected a value in [0, 1)' % (rate,))
    params.minMarkerDistanceRate = rate
    return params


def generate_marker_image(dictionary, marker_id, pixels, border=0):
    """The image of one marker: black square (with its black bit border) plus a white margin.

    Uses ``cv2.aruco.generateImageMarker`` (OpenCV 4.7+) or ``cv2.aruco.drawMarker``
    (4.2 – 4.6). The thesis' printed tags are ``pixels=900, border=50``.

    Parameters
    ----------
    dictionary : str, int or cv2.aruco.Dictionary
        See :func:`get_dictionary`.
    marker_id : int
        Id in the dictionary (0 .. number of markers - 1).
    pixels : int
        Side of the black square, px. A multiple of ``markerSize + 2`` (7 for
        ``DICT_ARUCO_ORIGINAL``) gives cells of equal size.
    border : int
        White margin around it, px.

    Returns
    -------
    ndarray of uint8, shape (pixels + 2 border, pixels + 2 border)
        0 black, 255 white.
    """
    aruco = aruco_module()
    d = get_dictionary(dictionary)
    n_markers = int(d.bytesList.shape[0])
    if not 0 <= int(marker_id) < n_markers:
        raise ValueError('marker id %r is outside the dictionary (0 .. %d)'
                         % (marker_id, n_markers - 1))
    cells = int(d.markerSize) + 2
    if int(pixels) < cells:
        raise ValueError('marker image of %r px is smaller than its %d cells' % (pixels, cells))
    if int(border) < 0:
        raise ValueError('border %r px: expected >= 0' % (border,))
    gen = getattr(aruco, 'generateImageMarker', None) or getattr(aruco, 'drawMarker', None)
    if gen is None:
        raise ArucoApiError('this OpenCV (%s) has neither cv2.aruco.generateImageMarker nor '
                            'cv2.aruco.drawMarker' % cv2.__version__)
    img = np.asarray(gen(d, int(marker_id), int(pixels)), dtype=np.uint8)
    b = int(border)
    if b:
        img = cv2.copyMakeBorder(img, b, b, b, b, cv2.BORDER_CONSTANT, value=255)
    return img


def marker_object_points(marker_size):
    """ndarray (4, 3): the corners of a marker of side ``marker_size`` in its own frame."""
    h = 0.5 * float(marker_size)
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


_PNP_FLAG = int(getattr(cv2, 'SOLVEPNP_IPPE_SQUARE', cv2.SOLVEPNP_ITERATIVE))


def solve_marker_pose(corners, marker_size, K, D=None):
    """Pose of one marker from its four image corners.

    Parameters
    ----------
    corners : array_like, shape (4, 2)
        Image corners, px, in ArUco's order (top-left, top-right, bottom-right, bottom-left
        of the printed marker).
    marker_size : float
        Side of the black square, m.
    K : array_like, shape (3, 3)
        Camera matrix.
    D : array_like or None
        Distortion coefficients (None: none).

    Returns
    -------
    (rvec, tvec) : ndarray (3,), ndarray (3,)
        Rodrigues vector (marker -> optical) and marker centre in the optical frame, m; both
        NaN when solvePnP fails.
    """
    obj = marker_object_points(marker_size)
    img = np.asarray(corners, dtype=np.float64).reshape(4, 1, 2)
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    if D is None or len(np.ravel(D)) == 0:
        D = np.zeros(5)
    else:
        D = np.asarray(D, dtype=np.float64).ravel()
    try:
        ok, rvec, tvec = cv2.solvePnP(obj.reshape(4, 1, 3), img, K, D, flags=_PNP_FLAG)
    except cv2.error:
        ok = False
    if not ok and _PNP_FLAG != cv2.SOLVEPNP_ITERATIVE:
        ok, rvec, tvec = cv2.solvePnP(obj.reshape(4, 1, 3), img, K, D, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return np.full(3, np.nan), np.full(3, np.nan)
    return np.asarray(rvec, dtype=float).reshape(3), np.asarray(tvec, dtype=float).reshape(3)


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


def marker_bits(dictionary, marker_id):
    """ndarray of bool (cells, cells): True where marker ``marker_id`` is white, border included."""
    d = get_dictionary(dictionary)
    cells = int(d.markerSize) + 2
    return generate_marker_image(d, marker_id, cells) > 127


def read_bits(gray, quad, cells, px_per_cell=8):
    """Sample the marker inside ``quad`` (TL, TR, BR, BL): bits (cells, cells) and contrast.

    The quad is warped to an upright square of ``px_per_cell`` px per cell; each cell's mean
    over its central half is compared with the midpoint of the darkest and brightest 10 % of
    cell means. Returns ``(bits, contrast)`` with ``bits`` True = white.
    """
    n = cells * px_per_cell
    src = np.asarray(quad, dtype=np.float32).reshape(4, 2)
    dst = np.array([[0, 0], [n, 0], [n, n], [0, n]], dtype=np.float32) - 0.5
    H = cv2.getPerspectiveTransform(src, dst)
    sq = cv2.warpPerspective(gray, H, (n, n), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE)
    q = px_per_cell // 4
    inner = slice(q, px_per_cell - q)
    means = sq.reshape(cells, px_per_cell, cells, px_per_cell)[:, inner, :, inner].mean(axis=(1, 3))
    lo, hi = np.percentile(means, 10), np.percentile(means, 90)
    return means > 0.5 * (lo + hi), float(hi - lo)


class CodeBook(object):
    """The codes of a dictionary, to identify the bits read inside a refined square.

    Parameters
    ----------
    dictionary : str, int or cv2.aruco.Dictionary
    max_errors : int or None
        Wrong inner bits tolerated; None: the dictionary's ``maxCorrectionBits`` (0 for
        ``DICT_ARUCO_ORIGINAL``, some of whose codes are rotations of others).
    """

    def __init__(self, dictionary=DEFAULT_DICTIONARY, max_errors=None):
        d = get_dictionary(dictionary)
        self.cells = int(d.markerSize) + 2
        n = int(d.bytesList.shape[0])
        self.codes = np.array([generate_marker_image(d, i, self.cells)[1:-1, 1:-1] > 127
                               for i in range(n)]).reshape(n, -1)
        self.max_errors = int(d.maxCorrectionBits if max_errors is None else max_errors)

    @staticmethod
    def identify_border(bits, max_errors=2):
        """True when the outer ring of ``bits`` (True = white) is black but for
        ``max_errors`` cells: worth refining."""
        bits = np.asarray(bits, dtype=bool)
        ring = np.concatenate([bits[0], bits[-1], bits[1:-1, 0], bits[1:-1, -1]])
        return int(np.sum(ring)) <= max_errors and not np.all(bits[1:-1, 1:-1] == bits[1, 1])

    def identify(self, bits, prefer=None):
        """Id and rotation of the marker whose bits (cells, cells; True = white, border
        included) were read upright, or None.

        Returns ``(id, k, errors)``: ``np.rot90(inner_bits, k)`` is the marker's code, so the
        marker's top-left corner is corner ``k`` of the square read. The black border may
        have one wrong cell. Among equally good matches ``prefer`` wins, then the lowest id.
        """
        bits = np.asarray(bits, dtype=bool)
        border = np.concatenate([bits[0], bits[-1], bits[1:-1, 0], bits[1:-1, -1]])
        if int(np.sum(border)) > 1:
            return None
        inner = bits[1:-1, 1:-1]
        best = None
        for k in range(4):
            errs = np.sum(self.codes != np.rot90(inner, k).ravel()[None, :], axis=1)
            cand = np.nonzero(errs <= self.max_errors)[0]
            for i in cand:
                preferred = prefer is not None and int(i) == int(prefer)
                key = (int(errs[i]), 0 if preferred else 1, int(i), k)
                if best is None or key < best:
                    best = key
        if best is None:
            return None
        return best[2], best[3], best[0]


def _point_in_quad(p, quad):
    return cv2.pointPolygonTest(np.asarray(quad, dtype=np.float32).reshape(-1, 1, 2),
                                (float(p[0]), float(p[1])), False) >= 0


class DetectionResult(object):
    """Markers found in one image.

    Attributes
    ----------
    ids : ndarray of int, shape (N,)
    corners : ndarray, shape (N, 4, 2)
        Image corners, px (top-left, top-right, bottom-right, bottom-left).
    rvecs : ndarray, shape (N, 3)
        Rodrigues rotation marker -> optical frame (NaN rows without a camera matrix).
    tvecs : ndarray, shape (N, 3)
        Marker centre in the optical frame (x right, y down, z forward), m.
    n_rejected : int
        Candidate squares the dictionary did not decode.
    """

    def __init__(self, ids, corners, rvecs, tvecs, n_rejected=0):
        self.ids = np.asarray(ids, dtype=int).reshape(-1)
        self.corners = np.asarray(corners, dtype=float).reshape(-1, 4, 2)
        self.rvecs = np.asarray(rvecs, dtype=float).reshape(-1, 3)
        self.tvecs = np.asarray(tvecs, dtype=float).reshape(-1, 3)
        self.n_rejected = int(n_rejected)

    def __len__(self):
        return len(self.ids)

    def __iter__(self):
        """Iterate ``(id, corners (4, 2), rvec (3,), tvec (3,))``."""
        for i in range(len(self.ids)):
            yield int(self.ids[i]), self.corners[i], self.rvecs[i], self.tvecs[i]

    def __repr__(self):
        return 'DetectionResult(ids=%s, %d rejected)' % (self.ids.tolist(), self.n_rejected)


def camera_matrix(fx, fy, cx, cy):
    """ndarray (3, 3): the pinhole matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


class ArucoMarkerDetector(object):
    """ArUco detection plus per-marker pose, on either OpenCV aruco API.

    Parameters
    ----------
    dictionary : str, int or cv2.aruco.Dictionary
        See :func:`get_dictionary`; the thesis' ``DICT_ARUCO_ORIGINAL`` by default.
    marker_size : float
        Side of the black square, m (0.15).
    K : array_like (3, 3) or None
        Camera matrix; without one only ids and corners are found (poses NaN).
    D : array_like or None
        Distortion coefficients (None: zero distortion, the thesis' calibration).
    corner_refinement : str
        ``'edges'`` (default): OpenCV's candidates (its markers and the promising squares
        it rejected) are refined by :func:`refine_quad`, decoded again by :class:`CodeBook`,
        and merged to one detection per marker (see ``_refine_and_merge``): the same
        answer on every OpenCV version, and right on the thesis' thin-margin tags, where
        OpenCV alone loses the marker (4.2 – 4.6) or returns a wrong square (4.7+).
        Otherwise one of OpenCV's methods (``'none'``, ``'subpix'``, ``'contour'``,
        ``'apriltag'``), used as it is (duplicates included).
    min_marker_distance_rate : float
        See :func:`detector_parameters`.
    """

    def __init__(self, dictionary=DEFAULT_DICTIONARY, marker_size=DEFAULT_MARKER_SIZE, K=None,
                 D=None, corner_refinement='edges',
                 min_marker_distance_rate=DEFAULT_MIN_MARKER_DISTANCE_RATE):
        if not float(marker_size) > 0.0 or not math.isfinite(float(marker_size)):
            raise ValueError('marker_size %r m: expected a positive length' % (marker_size,))
        self.dictionary = get_dictionary(dictionary)
        self.marker_size = float(marker_size)
        self.parameters = detector_parameters(corner_refinement, min_marker_distance_rate)
        self.corner_refinement = corner_refinement
        self._codebook = None
        #: ``'edges'``: OpenCV's rejected squares examined per image (the largest first).
        self.max_rejected_candidates = 32
        #: ``'edges'``: smallest grey-level difference between black and white cells.
        self.min_contrast = 20.0
        aruco = aruco_module()
        if has_detector_class():
            self._detector = aruco.ArucoDetector(self.dictionary, self.parameters)
        else:
            self._detector = None
        self.K = self.D = None
        if K is not None:
            self.set_camera(K, D)

    def set_camera(self, K, D=None):
        """Set the intrinsics: ``K`` (3, 3) and distortion ``D`` (any length OpenCV takes)."""
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        if not np.all(np.isfinite(K)) or K[0, 0] <= 0.0 or K[1, 1] <= 0.0:
            raise ValueError('camera matrix %r: expected finite values and positive fx, fy'
                             % (K.tolist(),))
        self.K = K
        self.D = (np.zeros(5) if D is None or len(np.ravel(D)) == 0
                  else np.asarray(D, dtype=np.float64).ravel())

    def find_markers(self, image):
        """Ids and corners only: ``(ids (N,), corners (N, 4, 2), n_rejected)``.

        ``image``: uint8, grey (H, W) or BGR (H, W, 3).
        """
        img = np.asarray(image)
        if img.dtype != np.uint8:
            raise ValueError('image: expected uint8 pixels, got %s' % img.dtype)
        if img.ndim == 3 and img.shape[2] == 3:
            gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        elif img.ndim == 2:
            gray = img
        else:
            raise ValueError('image: expected (H, W) grey or (H, W, 3) BGR, got shape %r'
                             % (img.shape,))
        if self._detector is not None:
            corners, ids, rejected = self._detector.detectMarkers(gray)
        else:
            corners, ids, rejected = aruco_module().detectMarkers(
                gray, self.dictionary, parameters=self.parameters)
        rejected = ([] if rejected is None
                    else [np.asarray(c, dtype=float).reshape(4, 2) for c in rejected])
        ids = np.zeros(0, dtype=int) if ids is None else np.asarray(ids, dtype=int).reshape(-1)
        corners = np.array([np.asarray(c, dtype=float).reshape(4, 2) for c in corners]
                           ).reshape(-1, 4, 2)
        if self.corner_refinement == 'edges':
            ids, corners, n_rej = self._refine_and_merge(gray, ids, corners, rejected)
        else:
            n_rej = len(rejected)
        order = np.argsort(ids, kind='mergesort')
        return ids[order], corners[order], n_rej

    def _refine_and_merge(self, gray, ids, corners, rejected):
        """``'edges'``: refine and decode every candidate, one detection per marker.

        Candidates are OpenCV's markers and those of its rejected squares whose black border
        reads right before refinement (OpenCV 4.7+ can reject the marker's true square and
        decode a wrong one instead). Each is refined (:func:`refine_quad`) and decoded again
        with :class:`CodeBook`; OpenCV's id only breaks ties. Of candidates whose centres
        fall inside each other's outline, the one with the sharpest edges is kept (a
        duplicate of the same marker, or a square inside a marker). Returns
        ``(ids, corners, n_rejected)``.
        """
        g = gray.astype(np.float32)
        if self._codebook is None:
            self._codebook = CodeBook(self.dictionary)
        book = self._codebook
        cands = [(int(i), q) for i, q in zip(ids, corners)]
        for q in sorted(rejected, key=lambda q: -abs(cv2.contourArea(q.astype(np.float32)))):
            if len(cands) >= len(ids) + self.max_rejected_candidates:
                break
            if book.identify_border(read_bits(g, q, book.cells)[0]):
                cands.append((None, q))
        kept = []                                 # (id, corners, score, area)
        for claimed, quad in cands:
            refined, score = refine_quad(g, quad, book.cells)
            bits, contrast = read_bits(g, refined, book.cells)
            found = book.identify(bits, prefer=claimed) if contrast >= self.min_contrast else None
            if found is None:
                continue
            mid, k, _ = found
            refined = np.roll(refined, -k, axis=0)    # corner 0 = the marker's top-left
            kept.append((mid, refined, score, abs(cv2.contourArea(refined.astype(np.float32)))))
        kept.sort(key=lambda e: -e[2])            # sharpest edges first
        out = []
        for mid, quad, score, area in kept:
            c = quad.mean(axis=0)
            if not any(_point_in_quad(c, oq) or _point_in_quad(oq.mean(axis=0), quad)
                       for _, oq, _, _ in out):
                out.append((mid, quad, score, area))
        n_rej = len(ids) + len(rejected) - len(out)
        if not out:
            return np.zeros(0, dtype=int), np.zeros((0, 4, 2)), n_rej
        return np.array([o[0] for o in out], dtype=int), np.array([o[1] for o in out]), n_rej

    def detect(self, image):
        """Detect the markers of ``image`` and their poses; returns :class:`DetectionResult`."""
        ids, corners, n_rej = self.find_markers(image)
        rvecs = np.full((len(ids), 3), np.nan)
        tvecs = np.full((len(ids), 3), np.nan)
        if self.K is not None:
            for i in range(len(ids)):
                rvecs[i], tvecs[i] = solve_marker_pose(corners[i], self.marker_size, self.K, self.D)
        return DetectionResult(ids, corners, rvecs, tvecs, n_rej)


def draw_detections(image, result, K=None, D=None, marker_size=DEFAULT_MARKER_SIZE):
    """An annotated copy of ``image`` (BGR): outlines and ids, pose axes, ``z`` in metres.

    Parameters
    ----------
    image : ndarray of uint8, (H, W) or (H, W, 3)
    result : DetectionResult
    K, D : camera matrix and distortion for the axes (no axes when K is None)
    marker_size : float
        Axis length is half of it.

    Returns
    -------
    ndarray of uint8, shape (H, W, 3)
    """
    aruco = aruco_module()
    img = np.asarray(image)
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
    if len(result) == 0:
        cv2.putText(out, 'no marker', (10, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 255), 2)
        return out
    corners = [c.reshape(1, 4, 2).astype(np.float32) for c in result.corners]
    aruco.drawDetectedMarkers(out, corners, result.ids.reshape(-1, 1).astype(np.int32))
    draw_axes = getattr(cv2, 'drawFrameAxes', None) or getattr(aruco, 'drawAxis', None)
    Dz = np.zeros(5) if D is None else np.asarray(D, dtype=np.float64).ravel()
    for mid, c, rvec, tvec in result:
        if K is not None and draw_axes is not None and np.all(np.isfinite(tvec)):
            draw_axes(out, np.asarray(K, dtype=np.float64), Dz, rvec.reshape(3, 1),
                      tvec.reshape(3, 1), 0.5 * marker_size)
        if np.all(np.isfinite(tvec)):
            x0, y0 = int(round(c[:, 0].min())), int(round(c[:, 1].max())) + 18
            cv2.putText(out, 'id %d z %.2f m' % (mid, tvec[2]), (x0, y0),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1)
    return out


def rvec_to_matrix(rvec):
    """ndarray (3, 3): rotation matrix of a Rodrigues vector."""
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))
    return R


def matrix_to_quaternion(R):
    """Quaternion ``(x, y, z, w)`` (w >= 0) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float).reshape(3, 3)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = ((R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s)
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = ((R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = ((R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s)
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    sign = -1.0 if w < 0.0 else 1.0
    return (sign * x / n, sign * y / n, sign * z / n, sign * w / n)


def rvec_to_quaternion(rvec):
    """Quaternion ``(x, y, z, w)`` of a Rodrigues vector; identity for a NaN vector."""
    rvec = np.asarray(rvec, dtype=float).reshape(3)
    if not np.all(np.isfinite(rvec)):
        return (0.0, 0.0, 0.0, 1.0)
    return matrix_to_quaternion(rvec_to_matrix(rvec))
