"""A debug picture of one image's detections: outlines and ids, pose axes, range.

:func:`draw_detections` draws a :class:`vision.aruco_detection.DetectionResult` on a BGR copy of
the image (the input is not modified): OpenCV's marker outlines and ids, each marker's axes
when a camera matrix is given (``cv2.drawFrameAxes``, or ``cv2.aruco.drawAxis`` on an OpenCV
without it), and its ``z`` in metres; ``'no marker'`` on an image without detections.
"""
import cv2
import numpy as np

from ar_markers_correction.vision.aruco_api import DEFAULT_MARKER_SIZE, aruco_module

__all__ = ['draw_detections']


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
