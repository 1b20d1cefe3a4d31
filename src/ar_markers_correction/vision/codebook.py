"""The bits of a marker read inside a quadrilateral, and a dictionary's codes to decode them.

Bits are ``(cells, cells)`` arrays of bool, True = white, the black border included
(``cells`` = the dictionary's ``markerSize`` + 2, 7 for ``DICT_ARUCO_ORIGINAL``), read upright
from the quad's first corner. :func:`read_bits` samples them in an image; :class:`CodeBook`
holds a dictionary's codes (taken from the marker images of
:func:`vision.aruco_api.generate_marker_image`, so the same on every OpenCV) and finds the id
and rotation of bits read in any of the four orientations; :func:`marker_bits` gives one
marker's bits. This is the decoding of the detector's ``'edges'`` refinement
(:class:`vision.aruco_detection.ArucoMarkerDetector`), independent of OpenCV's decoder.
"""
import cv2
import numpy as np

from ar_markers_correction.vision.aruco_api import (DEFAULT_DICTIONARY, generate_marker_image,
                                                    get_dictionary)

__all__ = ['marker_bits', 'read_bits', 'CodeBook']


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
    s = np.sort(means, axis=None)
    lo, hi = _percentile_of_sorted(s, 10.0), _percentile_of_sorted(s, 90.0)
    return means > 0.5 * (lo + hi), float(hi - lo)


def _percentile_of_sorted(s, q):
    """``np.percentile(s, q)`` (linear interpolation) of the ascending 1-d array ``s``."""
    pos = 0.01 * q * (len(s) - 1)
    i = min(int(pos), len(s) - 2)
    t = pos - i
    return float(s[i] + (s[i + 1] - s[i]) * t)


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
        #: inner bits packed to bytes -> ids with exactly that code (the exact-match lookup)
        self._exact = {}
        for i in range(n):
            self._exact.setdefault(np.packbits(self.codes[i]).tobytes(), []).append(i)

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
            rotated = np.rot90(inner, k).ravel()
            if self.max_errors == 0:             # exact matches only: a lookup
                cand = self._exact.get(np.packbits(rotated).tobytes(), ())
                errs = np.zeros(len(self.codes), dtype=int)
            else:
                errs = np.sum(self.codes != rotated[None, :], axis=1)
                cand = np.nonzero(errs <= self.max_errors)[0]
            for i in cand:
                preferred = prefer is not None and int(i) == int(prefer)
                key = (int(errs[i]), 0 if preferred else 1, int(i), k)
                if best is None or key < best:
                    best = key
        if best is None:
            return None
        return best[2], best[3], best[0]
