"""Unit tests of ar_markers_correction.nodes.image_conversion and detection_msgs (no roscore).

Duck-typed image messages, so they also run without ROS (Python 3.8 venv); the round trip
through a real sensor_msgs/Image runs where sensor_msgs is importable.
"""
from types import SimpleNamespace as NS

import numpy as np
import pytest

from ar_markers_correction.nodes.image_conversion import (ImageConversionError,
                                                          image_to_detector_input, image_to_numpy,
                                                          numpy_to_image)


class FakeImage(object):
    def __init__(self):
        self.header = None
        self.height = self.width = self.step = self.is_bigendian = 0
        self.encoding = ''
        self.data = b''


def test_round_trip_each_encoding():
    rng = np.random.default_rng(0)
    bgr = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    for enc, img in (('bgr8', bgr), ('rgb8', bgr), ('mono8', bgr[..., 0].copy())):
        msg = numpy_to_image(img, enc, msg_cls=FakeImage)
        assert (msg.height, msg.width, msg.encoding) == (5, 7, enc)
        assert msg.step == 7 * (1 if enc == 'mono8' else 3)
        np.testing.assert_array_equal(image_to_numpy(msg), img)
    rgb_msg = numpy_to_image(bgr[..., ::-1], 'rgb8', msg_cls=FakeImage)
    np.testing.assert_array_equal(image_to_detector_input(rgb_msg), bgr)


def test_padded_rows_and_list_data():
    img = np.arange(12, dtype=np.uint8).reshape(3, 4)
    padded = np.zeros((3, 6), np.uint8)
    padded[:, :4] = img
    msg = NS(height=3, width=4, step=6, encoding='mono8', data=list(padded.ravel()))
    np.testing.assert_array_equal(image_to_numpy(msg), img)
    tight = NS(height=3, width=4, step=4, encoding='8UC1', data=img.tobytes())
    assert image_to_numpy(tight).shape == (3, 4)


@pytest.mark.parametrize('msg, what', [
    (NS(height=2, width=2, step=4, encoding='16UC1', data=b'\0' * 8), 'encoding'),
    (NS(height=2, width=2, step=5, encoding='bgr8', data=b'\0' * 10), 'step'),
    (NS(height=2, width=2, step=6, encoding='bgr8', data=b'\0' * 7), 'bytes'),
    (NS(height=0, width=2, step=6, encoding='bgr8', data=b''), 'empty'),
])
def test_bad_images_name_the_problem(msg, what):
    with pytest.raises(ImageConversionError, match=what):
        image_to_numpy(msg)


def test_numpy_to_image_rejects_mismatched_arrays():
    with pytest.raises(ImageConversionError):
        numpy_to_image(np.zeros((4, 4), np.uint8), 'bgr8', msg_cls=FakeImage)
    with pytest.raises(ImageConversionError):
        numpy_to_image(np.zeros((4, 4, 3), np.float32), 'bgr8', msg_cls=FakeImage)
    with pytest.raises(ImageConversionError):
        numpy_to_image(np.zeros((4, 4), np.uint8), 'yuv422', msg_cls=FakeImage)


def test_real_sensor_msgs_image():
    msg_mod = pytest.importorskip('sensor_msgs.msg')
    import io
    img = np.random.default_rng(1).integers(0, 256, (6, 9, 3), dtype=np.uint8)
    msg = numpy_to_image(img, 'bgr8')
    assert isinstance(msg, msg_mod.Image)
    buf = io.BytesIO()
    msg.serialize(buf)
    back = msg_mod.Image()
    back.deserialize(buf.getvalue())
    np.testing.assert_array_equal(image_to_numpy(back), img)


def test_markers_from_detections_skips_nan_and_overrides_frame():
    from ar_markers_correction.vision.aruco_detection import DetectionResult
    from ar_markers_correction.nodes.detection_msgs import markers_from_detections

    class M(object):
        def __init__(self):
            self.header = NS(stamp=None, frame_id='')
            self.pose = NS(position=NS(x=0, y=0, z=0), orientation=NS(x=0, y=0, z=0, w=0))
            self.scale = NS(x=0, y=0, z=0)
            self.color = NS(r=0, g=0, b=0, a=0)

    class A(object):
        def __init__(self):
            self.markers = []

    res = DetectionResult([16, 20], np.zeros((2, 4, 2)), [[0, 0, 0], [np.nan] * 3],
                          [[0.1, -0.05, 1.5], [np.nan] * 3])
    hdr = NS(stamp='t', frame_id='camera_color_optical_frame')
    out = markers_from_detections(res, hdr, classes=(M, A))
    assert [m.id for m in out.markers] == [16]
    m = out.markers[0]
    assert (m.pose.position.x, m.pose.position.z) == (0.1, 1.5) and m.pose.orientation.w == 1.0
    assert m.header.stamp == 't' and m.header.frame_id == 'camera_color_optical_frame'
    out = markers_from_detections(res, hdr, frame_id='camera_aruco', classes=(M, A))
    assert out.markers[0].header.frame_id == 'camera_aruco'
