"""OpenCV's ``cv2.aruco`` on both API generations: dictionaries, detector parameters, marker images.

Every function here works with both generations of OpenCV's aruco API, chosen by feature, never
by version string:

* OpenCV 4.2 – 4.6 (Noetic has 4.2, Debian 12 4.6): module functions
  ``cv2.aruco.detectMarkers``, ``DetectorParameters_create``, ``drawMarker``;
* OpenCV 4.7+: the ``cv2.aruco.ArucoDetector`` class, ``DetectorParameters()``,
  ``generateImageMarker`` (``estimatePoseSingleMarkers`` is gone).

:func:`has_detector_class` tells which one is there (the detector of
:mod:`vision.aruco_detection` builds an ``ArucoDetector`` or calls ``detectMarkers`` by it). A
missing aruco module or call raises :class:`ArucoApiError` naming what was looked for; a bad
argument raises ValueError. Dictionaries are named as OpenCV names them
(``'DICT_ARUCO_ORIGINAL'``, ...) or given by OpenCV's integer id; marker images are uint8, 0
black, 255 white. Also here: the defaults of the thesis' tags (dictionary, marker size) and the
corner refinements the detector accepts.

Examples
--------
>>> d = get_dictionary('aruco_original')                  # doctest: +SKIP
>>> tag = generate_marker_image(d, 23, 900, 50)           # doctest: +SKIP
"""
import cv2
import numpy as np

__all__ = [
    'DEFAULT_DICTIONARY', 'DEFAULT_MARKER_SIZE', 'CORNER_REFINEMENTS', 'ArucoApiError',
    'aruco_module', 'has_detector_class', 'get_dictionary', 'dictionary_name',
    'DEFAULT_MIN_MARKER_DISTANCE_RATE', 'DEFAULT_ADAPTIVE_THRESH_WINDOWS',
    'OPENCV_ADAPTIVE_THRESH_WINDOWS', 'keeps_single_window_squares', 'threshold_windows',
    'DEFAULT_MIN_MARKER_PERIMETER_RATE', 'detector_parameters', 'generate_marker_image',
]

#: The thesis' dictionary (OpenCV's id 16, what its tag generator uses; SPEC "Detector input").
DEFAULT_DICTIONARY = 'DICT_ARUCO_ORIGINAL'
#: Side of the black marker square, m (SPEC: 0.15 m tags in the simulated world).
DEFAULT_MARKER_SIZE = 0.15
#: ``corner_refinement`` names of :class:`vision.aruco_detection.ArucoMarkerDetector` ->
#: cv2.aruco constant (``'edges'``: OpenCV's corners unrefined, then
#: :func:`vision.edge_refinement.refine_quad` and :class:`vision.codebook.CodeBook`).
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


#: OpenCV's own ``adaptiveThreshWinSizeMin, Max, Step``: three thresholdings (3, 13, 23 px).
OPENCV_ADAPTIVE_THRESH_WINDOWS = (3, 23, 10)
#: Default of ``adaptive_thresh_windows``: one thresholding, 13 px. With the ``'edges'``
#: refinement a candidate only has to be near the marker's edge; the same recall and accuracy
#: as OpenCV's three at about half the cost (bench/detector, docs/decisions.md). On an OpenCV
#: that drops squares found at one window only it is run as two windows, 13 and 23 px (see
#: :func:`threshold_windows`).
DEFAULT_ADAPTIVE_THRESH_WINDOWS = (13, 13, 10)

_SINGLE_WINDOW = []


def keeps_single_window_squares():
    """Whether this OpenCV's detector keeps a square that one threshold window alone found.

    OpenCV 4.2 (Noetic) groups the squares found at the different windows and keeps only
    squares of a group of two or more: with a single window it finds no marker at all (its
    ``_filterTooCloseCandidates``; 4.6 keeps lone squares). Told by feature, once per
    process: a clean 70 px marker with a 30 px white margin on a grey image is detected with
    one 13 px window.
    """
    if not _SINGLE_WINDOW:
        aruco = aruco_module()
        d = get_dictionary(DEFAULT_DICTIONARY)
        img = np.full((200, 200), 128, dtype=np.uint8)
        img[35:165, 35:165] = generate_marker_image(d, 16, 70, border=30)
        create = getattr(aruco, 'DetectorParameters_create', None)
        params = create() if create is not None else aruco.DetectorParameters()
        params.adaptiveThreshWinSizeMin = params.adaptiveThreshWinSizeMax = 13
        params.adaptiveThreshWinSizeStep = 10
        if has_detector_class():
            ids = aruco.ArucoDetector(d, params).detectMarkers(img)[1]
        else:
            ids = aruco.detectMarkers(img, d, parameters=params)[1]
        _SINGLE_WINDOW.append(ids is not None and 16 in np.ravel(ids).tolist())
    return _SINGLE_WINDOW[0]


def threshold_windows(adaptive_thresh_windows):
    """The ``(min, max, step)`` handed to OpenCV for the ``adaptive_thresh_windows`` asked.

    The same unless they give one window and :func:`keeps_single_window_squares` is False:
    then ``max = min + step`` (two windows, ``min`` and ``min + step``), because one finds
    nothing there. Raises ValueError unless ``3 <= min <= max`` and ``step >= 1``.
    """
    lo, hi, step = (int(v) for v in adaptive_thresh_windows)
    if not (3 <= lo <= hi and step >= 1):
        raise ValueError('adaptive_thresh_windows %r: expected (min, max, step) with '
                         '3 <= min <= max and step >= 1' % (tuple(adaptive_thresh_windows),))
    if hi - lo < step and not keeps_single_window_squares():
        hi = lo + step
    return lo, hi, step


#: Default of ``min_marker_perimeter_rate`` (OpenCV's ``minMarkerPerimeterRate``).
DEFAULT_MIN_MARKER_PERIMETER_RATE = 0.03


def detector_parameters(corner_refinement='edges',
                        min_marker_distance_rate=DEFAULT_MIN_MARKER_DISTANCE_RATE,
                        adaptive_thresh_windows=DEFAULT_ADAPTIVE_THRESH_WINDOWS,
                        min_marker_perimeter_rate=DEFAULT_MIN_MARKER_PERIMETER_RATE):
    """``cv2.aruco`` detector parameters on either API, with the corner refinement asked for.

    Parameters
    ----------
    corner_refinement : str
        One of :data:`CORNER_REFINEMENTS`; the OpenCV method is set (``'edges'`` is done
        afterwards by :class:`vision.aruco_detection.ArucoMarkerDetector`, so OpenCV's is
        off for it).
    min_marker_distance_rate : float
        OpenCV's ``minMarkerDistanceRate``: two candidates whose corners are closer than this
        fraction of the perimeter count as one. The thesis' tags have a white margin of only
        50/900 of the side: on a darker background the margin's outer edge is a second
        square 0.02 perimeters away from the marker's, and with OpenCV's default 0.05 the
        4.2 – 4.6 detector keeps that one, which does not decode: the marker is lost. 0.01
        keeps both; :class:`vision.aruco_detection.ArucoMarkerDetector` resolves the
        duplicates.
    adaptive_thresh_windows : sequence of 3 int
        ``(min, max, step)``: OpenCV's ``adaptiveThreshWinSizeMin``, ``...Max``, ``...Step``,
        px. The image is thresholded once per window ``min, min + step, ... <= max`` (each
        odd, >= 3): the cost of the detection grows with their number. One window is run
        as two where OpenCV needs them (:func:`threshold_windows`).
    min_marker_perimeter_rate : float
        OpenCV's ``minMarkerPerimeterRate``: candidates whose perimeter is below this
        fraction of the image's larger side are ignored (> 0, < 4).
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
    lo, hi, step = threshold_windows(adaptive_thresh_windows)
    params.adaptiveThreshWinSizeMin = lo
    params.adaptiveThreshWinSizeMax = hi
    params.adaptiveThreshWinSizeStep = step
    perim = float(min_marker_perimeter_rate)
    if not 0.0 < perim < 4.0:
        raise ValueError('min_marker_perimeter_rate %r: expected a value in (0, 4)' % (perim,))
    params.minMarkerPerimeterRate = perim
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
