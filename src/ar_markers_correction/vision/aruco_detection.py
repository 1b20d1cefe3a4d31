"""ROS-free ArUco detection and per-marker pose (numpy + OpenCV's ``cv2.aruco``).

:class:`ArucoMarkerDetector` finds the markers of a uint8 image (grey or BGR) and their poses
and returns a :class:`DetectionResult`: ids ascending, corners in ArUco's order (top-left,
top-right, bottom-right, bottom-left of the printed marker, px), and per marker the pose from
:func:`vision.marker_pose.solve_marker_pose` (``tvec`` the marker centre in the camera optical
frame, ``rvec`` Rodrigues; NaN without a camera matrix). It runs on both OpenCV aruco APIs
(:mod:`vision.aruco_api`): an ``ArucoDetector`` on 4.7+, ``cv2.aruco.detectMarkers`` on
4.2 – 4.6. With the default corner refinement ``'edges'`` OpenCV only proposes candidates:
corners come from :func:`vision.edge_refinement.refine_quad` and ids from
:class:`vision.codebook.CodeBook`, the same answer on every OpenCV version.

Cost options (``bench/detector`` measures them): OpenCV's adaptive-threshold windows (one of
13 px by default, see :data:`vision.aruco_api.DEFAULT_ADAPTIVE_THRESH_WINDOWS`), a search for
candidates in a shrunk image (``detection_width``; refined at full size), and ROI tracking
(``roi_tracking``: windows around the last image's markers between whole-image searches).

Examples
--------
>>> det = ArucoMarkerDetector('DICT_ARUCO_ORIGINAL', 0.15, K)     # doctest: +SKIP
>>> result = det.detect(bgr_image)                                # doctest: +SKIP
>>> for marker_id, xyz in zip(result.ids, result.tvecs): ...      # doctest: +SKIP
>>> debug = draw_detections(bgr_image, result, K)  # vision.drawing  # doctest: +SKIP
"""
import math

import cv2
import numpy as np

from ar_markers_correction.vision.aruco_api import (DEFAULT_ADAPTIVE_THRESH_WINDOWS,
                                                    DEFAULT_DICTIONARY, DEFAULT_MARKER_SIZE,
                                                    DEFAULT_MIN_MARKER_DISTANCE_RATE,
                                                    DEFAULT_MIN_MARKER_PERIMETER_RATE,
                                                    aruco_module, detector_parameters,
                                                    get_dictionary, has_detector_class)
from ar_markers_correction.vision.codebook import CodeBook, read_bits
from ar_markers_correction.vision.edge_refinement import refine_quad
from ar_markers_correction.vision.marker_pose import solve_marker_pose

__all__ = ['DetectionResult', 'ArucoMarkerDetector']


def _point_in_quad(p, quad):
    return cv2.pointPolygonTest(np.asarray(quad, dtype=np.float32).reshape(-1, 1, 2),
                                (float(p[0]), float(p[1])), False) >= 0


def _to_gray(image):
    """The uint8 grey image of ``image`` (grey (H, W) or BGR (H, W, 3)); ValueError else."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError('image: expected uint8 pixels, got %s' % img.dtype)
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim == 2:
        return img
    raise ValueError('image: expected (H, W) grey or (H, W, 3) BGR, got shape %r' % (img.shape,))


def _search_windows(quads, margin, width, height, min_size=16.0):
    """Boxes ``(x0, y0, x1, y1)`` (px, ints, clipped to the image) around ``quads``.

    Each quad's bounding box grows by ``margin`` times its larger side on every side (at
    least ``min_size`` px); overlapping boxes are merged into their union.
    """
    boxes = []
    for q in quads:
        lo, hi = q.min(axis=0), q.max(axis=0)
        grow = max(margin * float(np.max(hi - lo)), min_size)
        boxes.append([max(0, int(math.floor(lo[0] - grow))), max(0, int(math.floor(lo[1] - grow))),
                      min(width, int(math.ceil(hi[0] + grow)) + 1),
                      min(height, int(math.ceil(hi[1] + grow)) + 1)])
    merged = True
    while merged:
        merged = False
        for i in range(len(boxes)):
            for k in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[k]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    boxes[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]),
                                max(a[3], b[3])]
                    del boxes[k]
                    merged = True
                    break
            if merged:
                break
    return [tuple(b) for b in boxes]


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


class ArucoMarkerDetector(object):
    """ArUco detection plus per-marker pose, on either OpenCV aruco API.

    Parameters
    ----------
    dictionary : str, int or cv2.aruco.Dictionary
        See :func:`vision.aruco_api.get_dictionary`; the thesis' ``DICT_ARUCO_ORIGINAL`` by default.
    marker_size : float
        Side of the black square, m (0.15).
    K : array_like (3, 3) or None
        Camera matrix; without one only ids and corners are found (poses NaN).
    D : array_like or None
        Distortion coefficients (None: zero distortion, the thesis' calibration).
    corner_refinement : str
        ``'edges'`` (default): OpenCV's candidates (its markers and the promising squares
        it rejected) are refined by :func:`vision.edge_refinement.refine_quad`, decoded
        again by :class:`vision.codebook.CodeBook`, and merged to one detection per marker
        (see ``_refine_and_merge``): the same answer on every OpenCV version, and right on
        the thesis' thin-margin tags, where OpenCV alone loses the marker (4.2 – 4.6) or
        returns a wrong square (4.7+).
        Otherwise one of OpenCV's methods (``'none'``, ``'subpix'``, ``'contour'``,
        ``'apriltag'``), used as it is (duplicates included).
    min_marker_distance_rate, adaptive_thresh_windows, min_marker_perimeter_rate
        OpenCV's detector parameters, see :func:`vision.aruco_api.detector_parameters`.
    detection_width : int
        OpenCV looks for candidates in the image shrunk (``cv2.INTER_AREA``) to at most this
        width, px; ``'edges'`` then refines and decodes them in the full image. 0: in the
        full image.
    roi_tracking : bool
        Look for the markers of the last image only in windows around them (see
        :meth:`find_markers`); False: always the whole image.
    roi_margin : float
        Growth of each window beyond its marker's bounding box, on every side, in units of
        the box's larger side.
    full_frame_every : int
        With ``roi_tracking``: the whole image at least every this many images.
    """

    def __init__(self, dictionary=DEFAULT_DICTIONARY, marker_size=DEFAULT_MARKER_SIZE, K=None,
                 D=None, corner_refinement='edges',
                 min_marker_distance_rate=DEFAULT_MIN_MARKER_DISTANCE_RATE,
                 adaptive_thresh_windows=DEFAULT_ADAPTIVE_THRESH_WINDOWS,
                 min_marker_perimeter_rate=DEFAULT_MIN_MARKER_PERIMETER_RATE,
                 detection_width=0, roi_tracking=False, roi_margin=1.0, full_frame_every=10):
        if not float(marker_size) > 0.0 or not math.isfinite(float(marker_size)):
            raise ValueError('marker_size %r m: expected a positive length' % (marker_size,))
        if int(detection_width) < 0 or float(roi_margin) < 0.0 or int(full_frame_every) < 1:
            raise ValueError('detection_width %r px must be >= 0, roi_margin %r >= 0 and '
                             'full_frame_every %r >= 1'
                             % (detection_width, roi_margin, full_frame_every))
        self.dictionary = get_dictionary(dictionary)
        self.marker_size = float(marker_size)
        self.parameters = detector_parameters(corner_refinement, min_marker_distance_rate,
                                              adaptive_thresh_windows, min_marker_perimeter_rate)
        self.corner_refinement = corner_refinement
        self.detection_width = int(detection_width)
        self.roi_tracking = bool(roi_tracking)
        self.roi_margin = float(roi_margin)
        self.full_frame_every = int(full_frame_every)
        self._codebook = None
        #: ``'edges'``: OpenCV's rejected squares examined per image (the largest first).
        self.max_rejected_candidates = 32
        #: ``'edges'``: smallest grey-level difference between black and white cells.
        self.min_contrast = 20.0
        self._detector = self._opencv_detector(self.parameters)
        #: parameters (and 4.7+ detector) for a shrunk image: OpenCV's 3 px from the border
        #: would be 3 / s px of the full image there, so it is 3 s (at least 1)
        self._shrunk = None
        if self.detection_width:
            self._shrunk_parameters = detector_parameters(
                corner_refinement, min_marker_distance_rate, adaptive_thresh_windows,
                min_marker_perimeter_rate)
        self.K = self.D = None
        if K is not None:
            self.set_camera(K, D)
        #: ``roi_tracking``: counts of images searched in windows / in full
        self.window_searches = 0
        self.full_searches = 0
        self.reset_tracking()

    def _opencv_detector(self, parameters):
        """An ``ArucoDetector`` with ``parameters`` on OpenCV 4.7+, None before."""
        if has_detector_class():
            return aruco_module().ArucoDetector(self.dictionary, parameters)
        return None

    def reset_tracking(self):
        """Forget the last markers: the next image is searched whole."""
        self._tracks = None           # (ids (N,), corners (N, 4, 2), image shape) or None
        self._since_full = 0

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

        ``image``: uint8, grey (H, W) or BGR (H, W, 3). With ``roi_tracking``, when the last
        image (of the same size) had markers and fewer than ``full_frame_every`` images
        were searched in windows since the last whole search, only windows around the last
        markers (``roi_margin``) are searched; if one of those markers is not found in them,
        the whole image is searched again at once. A marker entering the view away from
        the windows is found at the next whole search.
        """
        gray = _to_gray(image)
        tr = self._tracks
        if (self.roi_tracking and tr is not None and tr[2] == gray.shape
                and self._since_full + 1 < self.full_frame_every):
            found = self._find(gray, _search_windows(tr[1], self.roi_margin, gray.shape[1],
                                                     gray.shape[0]))
            if set(tr[0].tolist()) <= set(found[0].tolist()):
                self._since_full += 1
                self.window_searches += 1
                self._tracks = (found[0], found[1], gray.shape) if len(found[0]) else None
                return found
        found = self._find(gray, None)
        self.full_searches += 1
        self._since_full = 0
        self._tracks = (found[0], found[1], gray.shape) if len(found[0]) else None
        return found

    def _find(self, gray, windows):
        """Markers of ``gray`` found in ``windows`` (boxes ``(x0, y0, x1, y1)``; None: the
        whole image): ``(ids ascending, corners, n_rejected)``."""
        h, w = gray.shape[:2]
        s = 1.0
        if self.detection_width and w > self.detection_width:
            s = self.detection_width / float(w)
        ids, corners, rejected = [], [], []
        for x0, y0, x1, y1 in (windows if windows is not None else [(0, 0, w, h)]):
            i, c, r = self._opencv_candidates(gray[y0:y1, x0:x1], s)
            off = np.array([x0, y0], dtype=float)
            ids.append(i)
            corners.append(c + off)
            rejected.extend(q + off for q in r)
        ids = np.concatenate(ids) if ids else np.zeros(0, dtype=int)
        corners = np.concatenate(corners) if corners else np.zeros((0, 4, 2))
        if self.corner_refinement == 'edges':
            ids, corners, n_rej = self._refine_and_merge(gray, ids, corners, rejected)
        else:
            n_rej = len(rejected)
        order = np.argsort(ids, kind='mergesort')
        return ids[order], corners[order], n_rej

    def _opencv_candidates(self, gray, s):
        """OpenCV's markers and rejected squares in ``gray`` shrunk by ``s`` (<= 1), in the
        pixels of ``gray``: ``(ids (N,), corners (N, 4, 2), [rejected (4, 2)])``."""
        h, w = gray.shape[:2]
        img, sx, sy = gray, 1.0, 1.0
        params, detector = self.parameters, self._detector
        if s < 1.0:
            dw, dh = max(1, int(round(w * s))), max(1, int(round(h * s)))
            img = cv2.resize(gray, (dw, dh), interpolation=cv2.INTER_AREA)
            sx, sy = dw / float(w), dh / float(h)
            params = self._shrunk_parameters
            border = max(1, int(round(self.parameters.minDistanceToBorder * s)))
            if self._shrunk is None or self._shrunk[0] != border:
                params.minDistanceToBorder = border
                self._shrunk = (border, self._opencv_detector(params))
            detector = self._shrunk[1]
        if min(img.shape[:2]) < 8:
            return np.zeros(0, dtype=int), np.zeros((0, 4, 2)), []
        if detector is not None:
            corners, ids, rejected = detector.detectMarkers(img)
        else:
            corners, ids, rejected = aruco_module().detectMarkers(
                img, self.dictionary, parameters=params)
        scale = np.array([sx, sy])

        def back(c):                    # pixel centres: p = (p' + 0.5) / s - 0.5
            q = np.asarray(c, dtype=float).reshape(4, 2)
            return q if s >= 1.0 else (q + 0.5) / scale - 0.5
        rejected = [] if rejected is None else [back(c) for c in rejected]
        ids = np.zeros(0, dtype=int) if ids is None else np.asarray(ids, dtype=int).reshape(-1)
        corners = np.array([back(c) for c in corners]).reshape(-1, 4, 2)
        return ids, corners, rejected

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
        if not len(ids) and not rejected:
            return np.zeros(0, dtype=int), np.zeros((0, 4, 2)), 0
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
