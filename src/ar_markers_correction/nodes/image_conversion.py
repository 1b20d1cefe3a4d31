"""sensor_msgs/Image <-> numpy for 8-bit images, without cv_bridge (ROS-free: duck-typed).

Only what the detector and the simulator need: ``bgr8``, ``rgb8``, ``mono8`` (and their
OpenCV aliases ``8UC3`` = bgr8, ``8UC1`` = mono8), any row ``step`` (padded rows are
accepted). :func:`image_to_numpy` reads any object with the fields of a sensor_msgs/Image;
:func:`numpy_to_image` fills a new ``sensor_msgs.msg.Image`` (imported then) or an instance of
the class it is given.
"""
import numpy as np

__all__ = ['ImageConversionError', 'ENCODINGS', 'image_to_numpy', 'image_to_detector_input',
           'numpy_to_image']

#: encoding -> channels of the supported 8-bit encodings.
ENCODINGS = {'bgr8': 3, 'rgb8': 3, 'mono8': 1, '8UC3': 3, '8UC1': 1}


class ImageConversionError(ValueError):
    """An image message that cannot be read: names the field and what was expected."""


def image_to_numpy(msg):
    """The pixels of an 8-bit image message.

    Parameters
    ----------
    msg : sensor_msgs/Image (or any object with ``height, width, encoding, step, data``)

    Returns
    -------
    ndarray of uint8, shape (height, width, 3) or (height, width); a view of ``msg.data``
    when possible (read-only).

    Raises
    ------
    ImageConversionError
        For an unsupported encoding or a ``data``/``step`` that do not hold the image.
    """
    enc = str(msg.encoding)
    if enc not in ENCODINGS:
        raise ImageConversionError('image encoding %r is not supported: expected one of %s'
                                   % (enc, ', '.join(sorted(ENCODINGS))))
    ch = ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h <= 0 or w <= 0:
        raise ImageConversionError('image is empty (%dx%d)' % (w, h))
    if step < w * ch:
        raise ImageConversionError('image step %d is smaller than width %d x %d channel(s)'
                                   % (step, w, ch))
    data = msg.data
    buf = np.frombuffer(data, dtype=np.uint8) if isinstance(data, (bytes, bytearray, memoryview)) \
        else np.asarray(data, dtype=np.uint8)
    if buf.size < step * h:
        raise ImageConversionError('image data has %d bytes, expected step %d x height %d = %d'
                                   % (buf.size, step, h, step * h))
    rows = buf[:step * h].reshape(h, step)[:, :w * ch]
    return rows.reshape(h, w, ch) if ch == 3 else rows.reshape(h, w)


def image_to_detector_input(msg):
    """The image as the detector takes it: BGR (H, W, 3) or grey (H, W), uint8."""
    img = image_to_numpy(msg)
    if str(msg.encoding) == 'rgb8':
        img = np.ascontiguousarray(img[:, :, ::-1])
    return img


def numpy_to_image(img, encoding='bgr8', header=None, msg_cls=None):
    """A sensor_msgs/Image holding ``img``.

    Parameters
    ----------
    img : ndarray of uint8, (H, W, 3) for bgr8 / rgb8, (H, W) for mono8
    encoding : str
    header : std_msgs/Header or None
        Copied into the message (its stamp and frame_id).
    msg_cls : class or None
        The message class (default ``sensor_msgs.msg.Image``).
    """
    if encoding not in ENCODINGS:
        raise ImageConversionError('encoding %r is not supported: expected one of %s'
                                   % (encoding, ', '.join(sorted(ENCODINGS))))
    a = np.asarray(img)
    ch = ENCODINGS[encoding]
    shape_ok = (ch == 1 and a.ndim == 2) or (ch == 3 and a.ndim == 3 and a.shape[2] == 3)
    if a.dtype != np.uint8 or not shape_ok:
        raise ImageConversionError('array of %s %r cannot be a %s image'
                                   % (a.dtype, a.shape, encoding))
    if msg_cls is None:
        from sensor_msgs.msg import Image as msg_cls
    msg = msg_cls()
    if header is not None:
        msg.header = header
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(a.shape[1] * ch)
    msg.data = np.ascontiguousarray(a).tobytes()
    return msg
