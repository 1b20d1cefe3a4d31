"""Unit tests of ar_markers_correction.vision.codebook: bits read inside a quad, and their id and
rotation."""
import numpy as np
import pytest

cv2 = pytest.importorskip('cv2')
if not hasattr(cv2, 'aruco'):
    pytest.skip('this OpenCV has no aruco module', allow_module_level=True)

from ar_markers_correction.vision.aruco_api import generate_marker_image  # noqa: E402
from ar_markers_correction.vision.codebook import CodeBook, marker_bits, read_bits  # noqa: E402

#: The black square of marker 23 pasted into a grey canvas (140 px marker + 8 px margin).
TRUE_QUAD = np.array([[88, 68], [228, 68], [228, 208], [88, 208]], float) - 0.5


def canvas(marker_id=23):
    img = np.full((300, 300), 128, np.uint8)
    img[60:216, 80:236] = generate_marker_image(16, marker_id, 140, 8)
    return img.astype(np.float32)


def test_marker_bits_have_a_black_border():
    bits = marker_bits('DICT_ARUCO_ORIGINAL', 23)
    assert bits.shape == (7, 7) and bits.dtype == bool
    assert not bits[0].any() and not bits[-1].any() and not bits[:, 0].any()
    assert bits[1:-1, 1:-1].any()


def test_read_bits_of_a_marker():
    bits, contrast = read_bits(canvas(), TRUE_QUAD, 7)
    np.testing.assert_array_equal(bits, marker_bits(16, 23))
    assert contrast > 200.0
    _, flat = read_bits(np.full((300, 300), 128, np.float32), TRUE_QUAD, 7)
    assert flat == 0.0


def test_identify_in_every_rotation():
    book = CodeBook('DICT_ARUCO_ORIGINAL')
    assert book.cells == 7 and book.codes.shape == (1024, 25) and book.max_errors == 0
    bits = marker_bits(16, 23)
    assert book.identify(bits) == (23, 0, 0)
    for k in range(4):
        mid, kk, errors = book.identify(np.rot90(bits, -k))
        assert (mid, errors) == (23, 0)
        # np.rot90(inner bits read, kk) is the code
        np.testing.assert_array_equal(np.rot90(np.rot90(bits, -k)[1:-1, 1:-1], kk),
                                      bits[1:-1, 1:-1])
    assert CodeBook(16, max_errors=1).identify(_flip_inner(bits))[0] == 23
    assert book.identify(_flip_inner(bits)) is None


def test_border_checks():
    bits = marker_bits(16, 23)
    assert CodeBook.identify_border(bits)
    assert not CodeBook.identify_border(np.ones((7, 7), bool))
    assert not CodeBook.identify_border(np.zeros((7, 7), bool))      # all black: no code
    bad = bits.copy()
    bad[0, :2] = True                                                # two white border cells
    assert CodeBook(16).identify(bad) is None


def _flip_inner(bits):
    out = bits.copy()
    out[3, 3] = not out[3, 3]
    return out
