"""Unit tests of ar_markers_correction.vision.aruco_detection (no roscore), on rendered images.

Markers are rendered with ar_markers_correction.vision.render (the thesis' 0.15 m tags, 900 px
marker + 50 px white margin, on a grey background) in front of the robot at pose (0, 0, 0) with the
worlds' camera mount, and detected again. Accuracy is the error of the detected marker centre
(tvec, optical frame) against the true one, as a percentage of the true range:

* 1280x720 (the RealSense colour stream of the thesis, SPEC's K), ranges 0.5 .. 4.5 m,
  bearings up to ±31 deg, marker yaws -40, 0, 40 deg: every fully visible marker is found,
  with its id exactly, within 2 % of range (measured worst, OpenCV 4.2 / 4.6 / 4.10 alike:
  0.13 % at 0.5 m, 0.55 % at 2 m, 0.49 % at 3 m, 0.71 % at 4 m, 1.02 % at 4.5 m);
* 640x360 (K scaled by 0.5, what the live simulator renders): the same up to 3.5 m (worst
  1.2 %, at 2.5 m); farther the marker is < 20 px wide and the error reaches 2.0 % at 4 m and 2.7 %
  at 4.5 m (still no miss), so the long range is tested at full resolution.

The worst error per range is printed (``pytest -s``).
"""
import math

import numpy as np
import pytest

cv2 = pytest.importorskip('cv2')
if not hasattr(cv2, 'aruco'):
    pytest.skip('this OpenCV has no aruco module', allow_module_level=True)

from ar_markers_correction.vision import aruco_detection as ad  # noqa: E402
from ar_markers_correction.vision.aruco_api import (generate_marker_image,  # noqa: E402
                                                    has_detector_class)
from ar_markers_correction.vision.drawing import draw_detections  # noqa: E402
from ar_markers_correction.vision.marker_pose import (rvec_to_matrix,  # noqa: E402
                                                      rvec_to_quaternion)
from ar_markers_correction.sim.camera_geometry import (camera_position,  # noqa: E402
                                                       optical_positions)
from ar_markers_correction.sim.world import CameraModel, Marker  # noqa: E402
from ar_markers_correction.vision.render import MarkerRenderer, PinholeCamera  # noqa: E402
from ar_markers_correction.core.transforms import quaternion_to_matrix  # noqa: E402

MOUNT = CameraModel()
POSE = np.zeros(3)
CAM0 = camera_position(POSE, MOUNT)
RANGES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5)
BEARINGS_DEG = (-31, -20, -10, 0, 10, 20, 31)
YAWS_DEG = (-40, 0, 40)
TOL_PERCENT = 2.0


def place(marker_id, rng, bearing_deg, yaw_deg=0.0, dz=0.05):
    """A marker at ``rng`` m and ``bearing_deg`` (left positive) from the camera, 5 cm above
    it, facing the camera turned by ``yaw_deg``."""
    b = math.radians(bearing_deg)
    c = CAM0 + np.array([rng * math.cos(b), rng * math.sin(b), dz])
    return Marker(marker_id, c[0], c[1], c[2], math.pi + b + math.radians(yaw_deg))


def fully_in_image(renderer, marker, margin=3.0):
    c = renderer.marker_corners_image(POSE, marker)
    cam = renderer.camera
    return c is not None and np.all(c >= margin) and np.all(c[:, 0] <= cam.width - 1 - margin) \
        and np.all(c[:, 1] <= cam.height - 1 - margin)


def sweep(scale, ranges):
    """Worst error (% of range) per range, and the misses, over the bearing/yaw grid."""
    cam = PinholeCamera.spec(scale)
    det = ad.ArucoMarkerDetector('DICT_ARUCO_ORIGINAL', 0.15, cam.K)
    worst, misses, n = {}, [], 0
    for r in ranges:
        for b in BEARINGS_DEG:
            for yaw in YAWS_DEG:
                m = place(20, r, b, yaw)
                rd = MarkerRenderer([m], mount=MOUNT, camera=cam)
                if not fully_in_image(rd, m):
                    continue
                n += 1
                res = det.detect(rd.render(POSE))
                if res.ids.tolist() != [20]:
                    misses.append((r, b, yaw, res.ids.tolist()))
                    continue
                truth = optical_positions(POSE, MOUNT, m.position[None])[0]
                err = 100.0 * np.linalg.norm(res.tvecs[0] - truth) / np.linalg.norm(truth)
                worst[r] = max(worst.get(r, 0.0), err)
    print('\n%dx%d, %d views: worst error %% of range: %s' % (
        cam.width, cam.height, n, ', '.join('%.1f m %.2f' % kv for kv in sorted(worst.items()))))
    return worst, misses, n


def test_accuracy_full_resolution_over_the_working_volume():
    worst, misses, n = sweep(1.0, RANGES)
    assert n > 150
    assert not misses, 'missed or wrong ids (range, bearing, yaw, ids): %r' % misses
    assert set(worst) == set(RANGES)
    bad = dict((r, e) for r, e in worst.items() if e > TOL_PERCENT)
    assert not bad, 'error above %.0f %% of range at %r' % (TOL_PERCENT, bad)


def test_accuracy_half_resolution_up_to_3_5_m():
    worst, misses, n = sweep(0.5, [r for r in RANGES if r <= 3.5])
    assert n > 100
    assert not misses, 'missed or wrong ids (range, bearing, yaw, ids): %r' % misses
    bad = dict((r, e) for r, e in worst.items() if e > TOL_PERCENT)
    assert not bad, 'error above %.0f %% of range at %r' % (TOL_PERCENT, bad)


def test_several_markers_in_one_image_ids_exact_and_occlusion():
    cam = PinholeCamera.spec(0.5)
    markers = [place(16, 1.5, -20), place(17, 2.0, 0), place(25, 1.2, 18, 30),
               place(1023, 2.5, 10, -30)]
    rd = MarkerRenderer(markers, mount=MOUNT, camera=cam)
    det = ad.ArucoMarkerDetector(K=cam.K)
    res = det.detect(rd.render(POSE))
    assert res.ids.tolist() == [16, 17, 25, 1023]
    # a marker right behind a nearer one is hidden (painter's order)
    hidden = [place(18, 2.0, 0), place(19, 1.0, 0)]
    res = det.detect(MarkerRenderer(hidden, mount=MOUNT, camera=cam).render(POSE))
    assert res.ids.tolist() == [19]


def test_marker_seen_from_behind_is_not_drawn():
    cam = PinholeCamera.spec(0.5)
    m = place(20, 1.5, 0, 180)
    rd = MarkerRenderer([m], mount=MOUNT, camera=cam)
    img = rd.render(POSE, 'mono8')
    assert np.all(img == rd.background)


@pytest.mark.parametrize('marker_id', [0, 16, 20, 23, 25, 511, 1023])
def test_generated_marker_decodes_to_its_id(marker_id):
    img = generate_marker_image('DICT_ARUCO_ORIGINAL', marker_id, 900, 50)
    det = ad.ArucoMarkerDetector()
    ids, corners, _ = det.find_markers(img)
    assert ids.tolist() == [marker_id]
    # the black square's corners, to a pixel
    np.testing.assert_allclose(corners[0], [[50, 50], [950, 50], [950, 950], [50, 950]],
                               atol=1.5)
    # also on a grey background, smaller (the thin-margin case of the renderer)
    small = generate_marker_image('DICT_ARUCO_ORIGINAL', marker_id, 140, 8)
    canvas = np.full((300, 300), 128, np.uint8)
    canvas[60:216, 80:236] = small
    assert det.find_markers(canvas)[0].tolist() == [marker_id]


def test_noise_and_blur_still_detect_at_moderate_range():
    cam = PinholeCamera.spec(0.5)
    det = ad.ArucoMarkerDetector(K=cam.K)
    for r, b in ((1.0, 10), (2.0, -15), (2.5, 5)):
        m = place(22, r, b, 20)
        rd = MarkerRenderer([m], mount=MOUNT, camera=cam, noise_sigma=6.0, blur_sigma=1.0, seed=3)
        img = rd.render(POSE)
        assert np.std(img[:20, :20].astype(float)) > 3.0            # the noise is there
        res = det.detect(img)
        assert res.ids.tolist() == [22], (r, b)
        truth = optical_positions(POSE, MOUNT, m.position[None])[0]
        assert np.linalg.norm(res.tvecs[0] - truth) < 0.03 * r


def test_noise_is_seeded():
    cam = PinholeCamera.spec(0.25)
    m = [place(20, 1.0, 0)]
    a = MarkerRenderer(m, mount=MOUNT, camera=cam, noise_sigma=5.0, seed=7).render(POSE)
    b = MarkerRenderer(m, mount=MOUNT, camera=cam, noise_sigma=5.0, seed=7).render(POSE)
    c = MarkerRenderer(m, mount=MOUNT, camera=cam, noise_sigma=5.0, seed=8).render(POSE)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_orientation_from_rvec():
    """A marker facing the camera: its z axis points back at the camera, x right, y up.

    (A single marker's orientation is far less precise than its position: a few degrees at
    1 m in 1280x720; it is published, but the corrector uses the position only.)"""
    cam = PinholeCamera.spec(1.0)
    det = ad.ArucoMarkerDetector(K=cam.K)
    for yaw in (0.0, 40.0, -30.0):
        m = place(20, 1.0, 5, yaw)
        res = det.detect(MarkerRenderer([m], mount=MOUNT, camera=cam).render(POSE))
        R = rvec_to_matrix(res.rvecs[0])
        # marker axes in the optical frame: y up (optical -y) whatever the yaw
        np.testing.assert_allclose(R[:, 1], [0, -1, 0], atol=0.03)
        z_axis = R[:, 2]        # out of the face: towards the camera, turned by the yaw
        seen_yaw = -math.degrees(math.atan2(-z_axis[0], -z_axis[2])) - 5.0
        assert abs(seen_yaw - yaw) < 3.0, (yaw, seen_yaw)
        q = rvec_to_quaternion(res.rvecs[0])
        np.testing.assert_allclose(quaternion_to_matrix(q), R, atol=1e-9)


def test_detector_rejects_a_bad_marker_size():
    with pytest.raises(ValueError):
        ad.ArucoMarkerDetector(marker_size=0.0)


def test_detector_api_is_chosen_by_feature():
    det = ad.ArucoMarkerDetector()
    assert (det._detector is not None) == has_detector_class()


def test_without_camera_matrix_poses_are_nan_and_drawing_works():
    img = np.full((400, 400), 128, np.uint8)
    img[100:256, 100:256] = generate_marker_image(16, 21, 140, 8)
    det = ad.ArucoMarkerDetector()
    res = det.detect(img)
    assert res.ids.tolist() == [21] and np.all(np.isnan(res.tvecs))
    out = draw_detections(img, res)
    assert out.shape == (400, 400, 3)
    det.set_camera(PinholeCamera.spec(0.5).K)
    res = det.detect(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    assert np.all(np.isfinite(res.tvecs)) and res.tvecs[0, 2] > 0
    out = draw_detections(img, res, det.K, det.D, det.marker_size)
    assert out.shape == (400, 400, 3) and not np.array_equal(out[..., 0], out[..., 2])
    empty = draw_detections(np.full((50, 80, 3), 128, np.uint8),
                            det.detect(np.full((50, 80), 128, np.uint8)))
    assert empty.shape == (50, 80, 3)
    with pytest.raises(ValueError):
        det.detect(np.zeros((10, 10), np.float32))


@pytest.mark.parametrize('method', ['none', 'subpix'])
def test_opencv_refinements_still_available(method):
    cam = PinholeCamera.spec(0.5)
    img = np.full((cam.height, cam.width), 255, np.uint8)  # white surround: no margin issue
    img[100:240, 200:340] = generate_marker_image(16, 20, 140, 0)
    det = ad.ArucoMarkerDetector(K=cam.K, corner_refinement=method, min_marker_distance_rate=0.05)
    assert 20 in det.detect(img).ids.tolist()


def test_camera_scaling():
    full, half = PinholeCamera.spec(1.0), PinholeCamera.spec(0.5)
    assert (full.width, full.height, half.width, half.height) == (1280, 720, 640, 360)
    np.testing.assert_allclose(full.K, [[925.80536, 0, 653.48547], [0, 926.61908, 369.43317],
                                        [0, 0, 1]])
    assert half.fx == pytest.approx(925.80536 / 2) and half.cx == pytest.approx(326.4927, abs=1e-3)
    # the same point lands on the same place of the picture
    p = np.array([[0.3, -0.1, 2.0]])
    np.testing.assert_allclose((half.project(p) + 0.5) * 2.0, full.project(p) + 0.5)
