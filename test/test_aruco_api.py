"""Unit tests of ar_markers_correction.vision.aruco_api: dictionaries, detector parameters and
marker images on whichever OpenCV aruco API is installed."""
import numpy as np
import pytest

cv2 = pytest.importorskip('cv2')
if not hasattr(cv2, 'aruco'):
    pytest.skip('this OpenCV has no aruco module', allow_module_level=True)

from ar_markers_correction.vision import aruco_api as api  # noqa: E402


def test_dictionary_lookup():
    d = api.get_dictionary('DICT_ARUCO_ORIGINAL')
    assert d.markerSize == 5 and d.bytesList.shape[0] == 1024
    assert api.get_dictionary('aruco_original').markerSize == 5
    assert api.get_dictionary(16).bytesList.shape[0] == 1024
    assert api.get_dictionary(d) is d
    assert api.dictionary_name(16) == 'DICT_ARUCO_ORIGINAL'
    assert api.get_dictionary('DICT_4X4_50').markerSize == 4
    with pytest.raises(ValueError, match='DICT_ARUCO_ORIGINAL'):
        api.get_dictionary('DICT_NOPE')
    with pytest.raises(ValueError):
        api.get_dictionary(9999)
    with pytest.raises(ValueError):
        api.get_dictionary(1.5)
    with pytest.raises(ValueError):
        api.dictionary_name(9999)
    with pytest.raises(ValueError):
        api.generate_marker_image(d, 1024, 70)


def test_api_is_chosen_by_feature():
    assert api.has_detector_class() == hasattr(cv2.aruco, 'ArucoDetector')
    assert api.aruco_module() is cv2.aruco


def test_detector_parameters():
    for name in api.CORNER_REFINEMENTS:
        params = api.detector_parameters(name)
        assert params.cornerRefinementMethod == int(
            getattr(cv2.aruco, api.CORNER_REFINEMENTS[name]))
        assert params.minMarkerDistanceRate == pytest.approx(api.DEFAULT_MIN_MARKER_DISTANCE_RATE)
    assert api.detector_parameters('none', 0.05).minMarkerDistanceRate == pytest.approx(0.05)
    with pytest.raises(ValueError):
        api.detector_parameters('sharpest')
    with pytest.raises(ValueError):
        api.detector_parameters('edges', 1.0)


def _opencv_ids(img, lo, hi, step):
    """OpenCV's own detection with the windows ``(lo, hi, step)`` as they are."""
    create = getattr(cv2.aruco, 'DetectorParameters_create', None)
    params = create() if create is not None else cv2.aruco.DetectorParameters()
    params.adaptiveThreshWinSizeMin, params.adaptiveThreshWinSizeMax = lo, hi
    params.adaptiveThreshWinSizeStep = step
    d = api.get_dictionary(16)
    if api.has_detector_class():
        ids = cv2.aruco.ArucoDetector(d, params).detectMarkers(img)[1]
    else:
        ids = cv2.aruco.detectMarkers(img, d, parameters=params)[1]
    return [] if ids is None else np.ravel(ids).tolist()


def test_single_window_probe_and_threshold_windows():
    """The probe's verdict holds on another image (marker 23, 84 px, light background), and
    one window is handed to OpenCV as two exactly where one finds nothing."""
    img = np.full((360, 640), 170, dtype=np.uint8)
    img[100:224, 300:424] = api.generate_marker_image(16, 23, 84, border=20)
    single = _opencv_ids(img, 13, 13, 10) == [23]
    assert _opencv_ids(img, 13, 23, 10) == [23]          # two windows: found on every version
    assert api.keeps_single_window_squares() == single
    assert api.threshold_windows((13, 13, 10)) == ((13, 13, 10) if single else (13, 23, 10))
    assert api.threshold_windows((7, 12, 10)) == ((7, 12, 10) if single else (7, 17, 10))
    assert api.threshold_windows((3, 23, 10)) == (3, 23, 10)
    assert api.threshold_windows((3, 23, 20)) == (3, 23, 20)
    params = api.detector_parameters('edges', adaptive_thresh_windows=(13, 13, 10))
    assert (params.adaptiveThreshWinSizeMin, params.adaptiveThreshWinSizeMax) == \
        ((13, 13) if single else (13, 23))
    for bad in ((2, 13, 10), (13, 11, 10), (13, 13, 0)):
        with pytest.raises(ValueError):
            api.threshold_windows(bad)


@pytest.mark.parametrize('marker_id', [0, 23, 1023])
def test_generated_marker_image(marker_id):
    img = api.generate_marker_image('DICT_ARUCO_ORIGINAL', marker_id, 900, 50)
    assert img.shape == (1000, 1000) and img.dtype == np.uint8
    assert np.all(img[:50] == 255) and np.all(img[:, -50:] == 255)   # the white margin
    assert img[60, 60] == 0                                           # the black border
    assert set(np.unique(img).tolist()) == {0, 255}
    bare = api.generate_marker_image(16, marker_id, 70)
    assert bare.shape == (70, 70) and np.all(bare[:10] == 0)          # no margin: border first
    with pytest.raises(ValueError):
        api.generate_marker_image(16, marker_id, 6)
    with pytest.raises(ValueError):
        api.generate_marker_image(16, marker_id, 70, -1)
