"""Unit tests of ar_markers_correction.vision.edge_refinement: corners from the marker's outer
black edge."""
import numpy as np
import pytest

cv2 = pytest.importorskip('cv2')
if not hasattr(cv2, 'aruco'):
    pytest.skip('this OpenCV has no aruco module', allow_module_level=True)

from ar_markers_correction.vision.aruco_api import generate_marker_image  # noqa: E402
from ar_markers_correction.vision.edge_refinement import refine_quad  # noqa: E402

#: The black square of a 140 px marker with an 8 px margin pasted at (80, 60), px.
TRUE_QUAD = np.array([[88, 68], [228, 68], [228, 208], [88, 208]], float) - 0.5


def canvas(background=128):
    img = np.full((300, 300), background, np.uint8)
    img[60:216, 80:236] = generate_marker_image(16, 23, 140, 8)
    return img.astype(np.float32)


@pytest.mark.parametrize('offset', [(0.0, 0.0), (3.0, 3.0), (-3.0, 2.0)])
def test_offset_candidate_snaps_to_the_black_edge(offset):
    corners, score = refine_quad(canvas(), TRUE_QUAD + np.array(offset), 7)
    np.testing.assert_allclose(corners, TRUE_QUAD, atol=0.05)
    assert score > 100.0


def test_the_margins_outer_edge_is_not_taken():
    """The candidate on the white margin's outer edge (what OpenCV may find) refines inwards."""
    margin = np.array([[80, 60], [236, 60], [236, 216], [80, 216]], float) - 0.5
    corners, _ = refine_quad(canvas(90), margin, 7)
    np.testing.assert_allclose(corners, TRUE_QUAD, atol=0.05)


def test_no_edge_leaves_the_candidate():
    flat = np.full((300, 300), 128, np.float32)
    corners, score = refine_quad(flat, TRUE_QUAD, 7)
    np.testing.assert_array_equal(corners, TRUE_QUAD)
    assert score == 0.0
