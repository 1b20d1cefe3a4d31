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

from ar_markers_correction.vision.aruco_api import (DEFAULT_DICTIONARY, DEFAULT_MARKER_SIZE,
                                                    DEFAULT_MIN_MARKER_DISTANCE_RATE,
                                                    aruco_module, detector_parameters,
                                                    get_dictionary, has_detector_class)
from ar_markers_correction.vision.codebook import CodeBook, read_bits
from ar_markers_correction.vision.edge_refinement import refine_quad
from ar_markers_correction.vision.marker_pose import solve_marker_pose

__all__ = ['DetectionResult', 'ArucoMarkerDetector']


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
    min_marker_distance_rate : float
        See :func:`vision.aruco_api.detector_parameters`.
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
