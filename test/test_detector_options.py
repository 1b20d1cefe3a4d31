"""The detector's speed options keep recall and accuracy; ROI tracking follows and re-finds.

Frames are rendered (vision.render, seeded blur and noise as the live simulator) along the
simulated route of both bundled worlds; a marker counts as in view when its black square lies
3 px inside the image. Each option is compared with the detector on OpenCV's own threshold
windows (3, 13, 23 px: the detector before the options existed) on the same frames, and with
the truth: recall, ids, corner error (px) and position error (m). ROI tracking is checked on
hand-placed markers: one that moves within its window is found there (no whole-image search),
one that jumps out of it or disappears and comes back is found again at once by a whole-image
search, and one that enters the view elsewhere is found at the next whole-image search.
"""
import math

import numpy as np
import pytest

cv2 = pytest.importorskip('cv2')
if not hasattr(cv2, 'aruco'):
    pytest.skip('this OpenCV has no aruco module', allow_module_level=True)

from ar_markers_correction.paths import SOURCE_ROOT  # noqa: E402
from ar_markers_correction.sim.camera_geometry import (camera_position,  # noqa: E402
                                                       optical_positions)
from ar_markers_correction.sim.simulator import simulate  # noqa: E402
from ar_markers_correction.sim.world import CameraModel, Marker, load_world  # noqa: E402
from ar_markers_correction.vision import aruco_api  # noqa: E402
from ar_markers_correction.vision.aruco_detection import ArucoMarkerDetector  # noqa: E402
from ar_markers_correction.vision.render import MarkerRenderer, PinholeCamera  # noqa: E402

OPENCV_WINDOWS = dict(adaptive_thresh_windows=aruco_api.OPENCV_ADAPTIVE_THRESH_WINDOWS)
OPTIONS = {
    'default': {},
    'windows 3/23': dict(adaptive_thresh_windows=(3, 23, 20)),
    'detect <= 640 px': dict(detection_width=640),
    'roi tracking': dict(roi_tracking=True, full_frame_every=4),
}


def route_frames(world_name, scale, n=10, seed=5):
    """``n`` consecutive 10 Hz images of the world's route from a seeded start, with the
    truth ``{id: (corners (4, 2), optical centre (3,))}`` of the markers in view and the
    set of the ids drawn."""
    world = load_world('%s/config/worlds/%s.yaml' % (SOURCE_ROOT, world_name))
    run = simulate(world, seed=1)
    rd = MarkerRenderer.from_world(world, scale=scale, noise_sigma=2.0, blur_sigma=0.5,
                                   seed=seed)
    t0 = np.random.default_rng(seed).uniform(run.t[0], run.t[-1] - n / 10.0)
    idx = np.searchsorted(run.t, t0 + np.arange(n) / 10.0)
    frames = []
    for pose in run.pose[idx]:
        view = {}
        drawn = set(m.id for _, m, _ in rd.visible(pose))
        for _, m, _ in rd.visible(pose):
            c = rd.marker_corners_image(pose, m)
            if c is not None and np.all(c >= 3) and np.all(c[:, 0] <= rd.camera.width - 4) \
                    and np.all(c[:, 1] <= rd.camera.height - 4):
                view[m.id] = (c, optical_positions(pose, rd.mount, m.position[None])[0])
        frames.append((rd.render(pose), view, drawn))
    return rd.camera, frames


def score(det, frames):
    """``(recall, wrong ids, corner errors px, position errors m)`` over ``frames``."""
    n_view = found = wrong = 0
    corner, pos = [], []
    for img, view, drawn in frames:
        n_view += len(view)
        for mid, c, _, t in det.detect(img):
            wrong += mid not in drawn
            if mid not in view:
                continue                      # partly outside the image: not scored
            found += 1
            corner.append(np.mean(np.hypot(*(c - view[mid][0]).T)))
            pos.append(np.linalg.norm(t - view[mid][1]))
    return found / float(n_view), wrong, np.array(corner), np.array(pos)


@pytest.mark.parametrize('world_name', ['cirs_real', 'gazebo_sim'])
@pytest.mark.parametrize('scale', [0.5, 1.0])
def test_options_keep_recall_and_accuracy_on_the_bundled_worlds(world_name, scale):
    cam, frames = route_frames(world_name, scale)
    assert sum(len(v) for _, v, _ in frames) >= 5          # the stretch sees markers
    ref = score(ArucoMarkerDetector(K=cam.K, **OPENCV_WINDOWS), frames)
    assert ref[0] >= 0.95
    for name, kw in OPTIONS.items():
        recall, wrong, corner, pos = score(ArucoMarkerDetector(K=cam.K, **kw), frames)
        assert recall >= ref[0], (name, recall, ref[0])
        assert wrong == 0
        assert np.median(corner) <= np.median(ref[2]) + 0.05, name
        assert np.percentile(corner, 90) <= max(np.percentile(ref[2], 90) + 0.1, 0.5), name
        assert np.median(pos) <= np.median(ref[3]) * 1.25 + 0.001, name


MOUNT = CameraModel()
POSE = np.zeros(3)
CAM0 = camera_position(POSE, MOUNT)


def place(marker_id, rng, bearing_deg):
    b = math.radians(bearing_deg)
    c = CAM0 + np.array([rng * math.cos(b), rng * math.sin(b), 0.05])
    return Marker(marker_id, c[0], c[1], c[2], math.pi + b)


def view(markers, cam):
    rd = MarkerRenderer(markers, mount=MOUNT, camera=cam, noise_sigma=2.0, seed=4)
    return rd.render(POSE), {m.id: rd.marker_corners_image(POSE, m) for m in markers}


def assert_found(result, truth, tol_px=0.5):
    assert result[0].tolist() == sorted(truth)
    for mid, c in zip(result[0], result[1]):
        assert np.max(np.hypot(*(c - truth[mid]).T)) < tol_px


def test_roi_tracking_follows_a_marker_that_moves_within_its_window():
    cam = PinholeCamera.spec(0.5)
    det = ArucoMarkerDetector(K=cam.K, roi_tracking=True, full_frame_every=10)
    for k, bearing in enumerate((0.0, 1.0, 2.0, 3.0)):          # ~10 px per image
        img, truth = view([place(20, 1.5, bearing)], cam)
        assert_found(det.find_markers(img), truth)
        assert (det.full_searches, det.window_searches) == (1, k)
    # the full-image search comes back after full_frame_every images
    det = ArucoMarkerDetector(K=cam.K, roi_tracking=True, full_frame_every=3)
    for _ in range(6):
        det.find_markers(view([place(20, 1.5, 0.0)], cam)[0])
    assert (det.full_searches, det.window_searches) == (2, 4)


def test_roi_tracking_re_detects_after_a_jump_or_a_loss():
    cam = PinholeCamera.spec(0.5)
    det = ArucoMarkerDetector(K=cam.K, roi_tracking=True, full_frame_every=10)
    assert_found(det.find_markers(view([place(21, 1.5, -15.0)], cam)[0]),
                 view([place(21, 1.5, -15.0)], cam)[1])
    # jumps far out of its window: found at once by a whole-image search
    img, truth = view([place(21, 1.5, 15.0)], cam)
    assert_found(det.find_markers(img), truth)
    assert (det.full_searches, det.window_searches) == (2, 0)
    # gone, then back: every image is searched whole until it is found again
    empty = view([], cam)[0]
    assert det.find_markers(empty)[0].tolist() == []
    assert det.find_markers(empty)[0].tolist() == []
    img, truth = view([place(21, 2.0, 5.0)], cam)
    assert_found(det.find_markers(img), truth)
    assert (det.full_searches, det.window_searches) == (5, 0)


def test_roi_tracking_finds_a_new_marker_at_the_next_full_search():
    cam = PinholeCamera.spec(0.5)
    det = ArucoMarkerDetector(K=cam.K, roi_tracking=True, full_frame_every=3)
    one = [place(20, 1.5, -15.0)]
    two = one + [place(22, 1.5, 15.0)]
    assert det.find_markers(view(one, cam)[0])[0].tolist() == [20]      # whole
    assert det.find_markers(view(two, cam)[0])[0].tolist() == [20]      # window only
    assert det.find_markers(view(two, cam)[0])[0].tolist() == [20]      # window only
    img, truth = view(two, cam)
    assert_found(det.find_markers(img), truth)                          # whole again
    assert (det.full_searches, det.window_searches) == (2, 2)


def test_detection_on_a_shrunk_image_is_refined_at_full_resolution():
    cam = PinholeCamera.spec(1.0)
    markers = [place(16, 1.0, -20.0), place(17, 2.5, 0.0), place(18, 4.0, 15.0)]
    img, truth = view(markers, cam)
    full = ArucoMarkerDetector(K=cam.K).find_markers(img)
    small = ArucoMarkerDetector(K=cam.K, detection_width=640).find_markers(img)
    assert_found(full, truth)
    assert_found(small, truth)
    # the refinement finds the same edges from either candidate (its profiles start
    # elsewhere: a few hundredths of a pixel apart)
    assert np.max(np.abs(small[1] - full[1])) < 0.15


def test_detector_parameters_are_set_and_checked():
    p = aruco_api.detector_parameters('edges', 0.01, (5, 25, 10), 0.02)
    assert (p.adaptiveThreshWinSizeMin, p.adaptiveThreshWinSizeMax,
            p.adaptiveThreshWinSizeStep) == (5, 25, 10)
    assert p.minMarkerPerimeterRate == pytest.approx(0.02)
    for bad in ((2, 23, 10), (13, 7, 10), (3, 23, 0)):
        with pytest.raises(ValueError):
            aruco_api.detector_parameters('edges', 0.01, bad)
    with pytest.raises(ValueError):
        aruco_api.detector_parameters('edges', 0.01, (3, 23, 10), 0.0)
    for bad in (dict(detection_width=-1), dict(roi_margin=-0.5), dict(full_frame_every=0)):
        with pytest.raises(ValueError):
            ArucoMarkerDetector(**bad)
