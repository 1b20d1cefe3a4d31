"""ROS-free renderer of a world's ArUco markers into a pinhole camera image (numpy + OpenCV).

What the RealSense colour camera of the simulated TurtleBot would see, reduced to what the
ArUco detector needs: every marker of the world is a flat vertical square tile — the black
marker of side ``marker_size`` (0.15 m) with a white margin of ``border_fraction`` of it
(the thesis' tags: 900 px marker + 50 px border, so 50/900) — centred on the marker's
position (its ``z`` is the centre height) and facing its ``facing`` yaw, in front of a plain
grey background. No walls, floor, lighting or occlusion by obstacles; markers occlude each
other (painter's order: the farthest first).

Geometry, for a robot pose ``[x, y, yaw]`` and the world's camera mount
(:func:`sim.camera_geometry.camera_mount_matrix`, the same the simulator's detections use): the
tile's corners are put into the optical frame with :func:`sim.camera_geometry.optical_positions`,
projected with ``K`` (zero distortion, the thesis' calibration), and the marker texture is drawn
with ``cv2.warpPerspective`` through the homography from texture pixels to image pixels (pixel
centres at integer coordinates, so texture pixel ``(-0.5, -0.5)`` is the tile's top-left
corner). Each texture is generated with :func:`aruco_api.generate_marker_image` at a
resolution near the marker's projected size (a power-of-two cell size from 2 to 64 px), so
neither far nor close markers alias. Only the bounding box of each projected tile is warped.

A marker is drawn when its face looks towards the camera and its whole tile is at least
``near`` (0.05 m) in front of the camera; whatever falls outside the image is clipped.

Optional image degradation: Gaussian blur (``blur_sigma`` px) then Gaussian noise
(``noise_sigma`` grey levels), from a seeded generator (each frame's noise is a window at a
random offset into one bank of normals twice the image size: fast, and the same seed gives
the same images).

Examples
--------
>>> world = load_world('config/worlds/gazebo_sim.yaml')   # doctest: +SKIP
>>> r = MarkerRenderer.from_world(world, scale=0.5)                  # doctest: +SKIP
>>> bgr = r.render([1.6, 0.3, 0.0])                                  # doctest: +SKIP
"""
import math

import cv2
import numpy as np

from ar_markers_correction.sim.camera_geometry import camera_position, optical_positions
from ar_markers_correction.sim.world import CameraModel
from ar_markers_correction.vision.aruco_api import (DEFAULT_DICTIONARY, DEFAULT_MARKER_SIZE,
                                                    generate_marker_image, get_dictionary)

__all__ = ['SPEC_FX', 'SPEC_FY', 'SPEC_CX', 'SPEC_CY', 'SPEC_WIDTH', 'SPEC_HEIGHT',
           'BORDER_FRACTION', 'PinholeCamera', 'MarkerRenderer']

#: The thesis' RealSense D435i colour calibration (SPEC "Detector input"), px.
SPEC_FX, SPEC_FY, SPEC_CX, SPEC_CY = 925.80536, 926.61908, 653.48547, 369.43317
SPEC_WIDTH, SPEC_HEIGHT = 1280, 720
#: White margin of a printed tag as a fraction of the black marker side (50 px / 900 px).
BORDER_FRACTION = 50.0 / 900.0


class PinholeCamera(object):
    """Intrinsics of an undistorted pinhole camera.

    Parameters
    ----------
    fx, fy, cx, cy : float
        Focal lengths and principal point, px (pixel centres at integer coordinates).
    width, height : int
        Image size, px.
    frame_id : str
        Name of the optical frame (for the ROS wrappers).
    """

    def __init__(self, fx, fy, cx, cy, width, height, frame_id='camera_color_optical_frame'):
        self.fx, self.fy, self.cx, self.cy = float(fx), float(fy), float(cx), float(cy)
        self.width, self.height = int(width), int(height)
        self.frame_id = str(frame_id)
        if not (self.fx > 0 and self.fy > 0 and self.width > 0 and self.height > 0):
            raise ValueError('PinholeCamera: expected positive fx, fy, width, height, got '
                             '%r, %r, %r, %r' % (fx, fy, width, height))

    @classmethod
    def spec(cls, scale=1.0, frame_id='camera_color_optical_frame'):
        """The thesis' 1280x720 camera, resized by ``scale`` (0.5 -> 640x360, K scaled).

        The image is resampled as a whole: ``f' = s f`` and ``c' = s (c + 0.5) - 0.5`` (pixel
        centres stay at integer coordinates).
        """
        s = float(scale)
        if not s > 0.0:
            raise ValueError('PinholeCamera.spec: scale %r: expected > 0' % (scale,))
        return cls(SPEC_FX * s, SPEC_FY * s, (SPEC_CX + 0.5) * s - 0.5, (SPEC_CY + 0.5) * s - 0.5,
                   int(round(SPEC_WIDTH * s)), int(round(SPEC_HEIGHT * s)), frame_id)

    @property
    def K(self):
        """ndarray (3, 3): the camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self):
        """ndarray (5,): zero distortion (plumb_bob)."""
        return np.zeros(5)

    def project(self, p):
        """Pixels ``(N, 2)`` of optical-frame points ``p`` (N, 3) (z > 0 assumed)."""
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        return np.column_stack([self.fx * p[:, 0] / p[:, 2] + self.cx,
                                self.fy * p[:, 1] / p[:, 2] + self.cy])

    def __repr__(self):
        return 'PinholeCamera(%dx%d, fx=%.3f, fy=%.3f, cx=%.3f, cy=%.3f)' % (
            self.width, self.height, self.fx, self.fy, self.cx, self.cy)


class MarkerRenderer(object):
    """Renders markers seen from a robot pose.

    Parameters
    ----------
    markers : list of sim.world.Marker
        Id, centre ``(x, y, z)`` and face yaw ``facing`` of each marker, world frame.
    mount : sim.world.CameraModel
        The camera mount on ``base_link`` (only ``mount_xyz``, ``mount_rpy`` are used; the
        field-of-view limits of the detection model are not: the image decides).
    camera : PinholeCamera
        Intrinsics and image size (default: the thesis' 1280x720).
    dictionary : str or int
        ArUco dictionary of the printed markers (``DICT_ARUCO_ORIGINAL``).
    marker_size : float
        Side of the black square, m (0.15).
    border_fraction : float
        White margin on each side, as a fraction of ``marker_size`` (50/900).
    background : int
        Grey level of the background, 0 – 255.
    noise_sigma : float
        Standard deviation of the additive Gaussian pixel noise, grey levels (0: none).
    blur_sigma : float
        Standard deviation of the Gaussian blur, px (0: none).
    seed : int or None
        Seed of the noise generator.
    near : float
        A tile with any corner closer than this in front of the camera is not drawn, m.
    """

    def __init__(self, markers, mount=None, camera=None, dictionary=DEFAULT_DICTIONARY,
                 marker_size=DEFAULT_MARKER_SIZE, border_fraction=BORDER_FRACTION, background=128,
                 noise_sigma=0.0, blur_sigma=0.0, seed=None, near=0.05):
        self.markers = list(markers)
        self.mount = mount if mount is not None else CameraModel()
        self.camera = camera if camera is not None else PinholeCamera.spec()
        self.dictionary = get_dictionary(dictionary)
        self.marker_size = float(marker_size)
        self.border_fraction = float(border_fraction)
        self.background = int(background)
        self.noise_sigma = float(noise_sigma)
        self.blur_sigma = float(blur_sigma)
        self.near = float(near)
        self.rng = np.random.default_rng(seed)
        if not self.marker_size > 0.0 or self.border_fraction < 0.0:
            raise ValueError('MarkerRenderer: marker_size %r m must be > 0 and border_fraction '
                             '%r >= 0' % (marker_size, border_fraction))
        if not 0 <= self.background <= 255:
            raise ValueError('MarkerRenderer: background %r: expected 0 .. 255' % (background,))
        if self.noise_sigma < 0.0 or self.blur_sigma < 0.0:
            raise ValueError('MarkerRenderer: noise_sigma and blur_sigma must be >= 0')
        self._cells = int(self.dictionary.markerSize) + 2
        self._textures = {}
        self._noise_bank = None
        n_dict = int(self.dictionary.bytesList.shape[0])
        for m in self.markers:
            if not 0 <= m.id < n_dict:
                raise ValueError('MarkerRenderer: marker id %d is not in the dictionary (0 .. %d)'
                                 % (m.id, n_dict - 1))

    @classmethod
    def from_world(cls, world, scale=1.0, **kwargs):
        """A renderer of ``world``'s markers with its camera mount and the thesis' camera
        resized by ``scale`` (its optical frame name from the world)."""
        camera = PinholeCamera.spec(scale, frame_id=world.camera.frame_id)
        return cls(world.markers, mount=world.camera, camera=camera, **kwargs)

    # -- geometry ------------------------------------------------------------------------

    def tile_corners_world(self, marker, extent=None):
        """World corners (4, 3) of a square of side ``extent`` (default: the whole tile) on
        ``marker``: top-left, top-right, bottom-right, bottom-left as seen from its front."""
        if extent is None:
            extent = self.marker_size * (1.0 + 2.0 * self.border_fraction)
        c = marker.position
        right = np.array([-math.sin(marker.facing), math.cos(marker.facing), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        h = 0.5 * float(extent)
        return np.array([c - h * right + h * up, c + h * right + h * up,
                         c + h * right - h * up, c - h * right - h * up])

    def marker_corners_image(self, pose, marker):
        """Image corners (4, 2) of the black square of ``marker`` (ArUco's corner order), px;
        None when it is not in front of the camera. For tests: what a perfect detector finds."""
        p = optical_positions(pose, self.mount, self.tile_corners_world(marker, self.marker_size))
        if np.any(p[:, 2] < self.near):
            return None
        return self.camera.project(p)

    def _texture(self, marker_id, cell_px):
        key = (marker_id, cell_px)
        tex = self._textures.get(key)
        if tex is None:
            side = self._cells * cell_px
            border = int(round(self.border_fraction * side))
            tex = generate_marker_image(self.dictionary, marker_id, side, border)
            self._textures[key] = tex
        return tex

    def visible(self, pose):
        """``[(depth, marker, optical corners (4, 3))]`` of the markers that would be drawn,
        farthest first."""
        cam = camera_position(pose, self.mount)
        out = []
        for m in self.markers:
            if float(np.dot(m.normal, cam - m.position)) <= 0.0:
                continue                          # seen from behind (or edge-on)
            p = optical_positions(pose, self.mount, self.tile_corners_world(m))
            if np.any(p[:, 2] < self.near):
                continue
            out.append((float(np.mean(p[:, 2])), m, p))
        out.sort(key=lambda e: -e[0])
        return out

    # -- drawing -------------------------------------------------------------------------

    def render_gray(self, pose):
        """The image (H, W) uint8 seen from robot pose ``[x, y, yaw]``, before noise."""
        cam = self.camera
        img = np.full((cam.height, cam.width), self.background, dtype=np.uint8)
        for depth, m, p in self.visible(pose):
            dst = cam.project(p)
            x0 = max(int(math.floor(dst[:, 0].min())), 0)
            y0 = max(int(math.floor(dst[:, 1].min())), 0)
            x1 = min(int(math.ceil(dst[:, 0].max())) + 1, cam.width)
            y1 = min(int(math.ceil(dst[:, 1].max())) + 1, cam.height)
            if x1 <= x0 or y1 <= y0:
                continue                          # entirely outside the image
            # texture cells near the projected cell size (power of two, 2 .. 64 px)
            side_px = max(np.hypot(*(dst[1] - dst[0])), np.hypot(*(dst[3] - dst[0])))
            cell_proj = side_px / (1.0 + 2.0 * self.border_fraction) / self._cells
            cell_px = int(min(64, max(2, 2 ** int(math.ceil(math.log2(max(cell_proj, 1.0)))))))
            tex = self._texture(m.id, cell_px)
            # the texture's margin is a whole number of pixels: map the black square's
            # corners (exact) rather than the tile's, whose extent is rounded
            n = tex.shape[0]
            b = 0.5 * (n - self._cells * cell_px)
            src = np.array([[b - 0.5, b - 0.5], [n - b - 0.5, b - 0.5], [n - b - 0.5, n - b - 0.5],
                            [b - 0.5, n - b - 0.5]], dtype=np.float32)
            square = cam.project(optical_positions(
                pose, self.mount, self.tile_corners_world(m, self.marker_size)))
            H = cv2.getPerspectiveTransform(src, (square - [x0, y0]).astype(np.float32))
            size = (x1 - x0, y1 - y0)
            # texture and coverage warped with a zero border: along the tile's outline both
            # fall off together, so the colour is premultiplied by the coverage (antialiased)
            color = cv2.warpPerspective(tex.astype(np.float32), H, size, flags=cv2.INTER_LINEAR,
                                        borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
            alpha = cv2.warpPerspective(np.ones(tex.shape, np.float32), H, size,
                                        flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                        borderValue=0.0)
            roi = img[y0:y1, x0:x1].astype(np.float32)
            blended = np.rint(roi * (1.0 - alpha) + color)
            img[y0:y1, x0:x1] = np.clip(blended, 0, 255).astype(np.uint8)
        return img

    def degrade(self, img):
        """Blur then noise a grey image (uint8), as configured; returns a new array."""
        out = img
        if self.blur_sigma > 0.0:
            out = cv2.GaussianBlur(out, (0, 0), self.blur_sigma)
        if self.noise_sigma > 0.0:
            noise = self._noise_field(out.shape) * np.float32(self.noise_sigma)
            noisy = out.astype(np.float32) + noise
            out = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        return out

    def _noise_field(self, shape):
        """Standard normal noise of ``shape``: a window at a random offset into a seeded bank
        of twice the image size (drawing a full frame of normals costs ~30 ms at 1280x720)."""
        size = int(shape[0]) * int(shape[1])
        if self._noise_bank is None or len(self._noise_bank) < 2 * size:
            self._noise_bank = self.rng.standard_normal(2 * size, dtype=np.float32)
        start = int(self.rng.integers(0, len(self._noise_bank) - size + 1))
        return self._noise_bank[start:start + size].reshape(shape)

    def render(self, pose, encoding='bgr8'):
        """The camera image seen from robot pose ``[x, y, yaw]``.

        Parameters
        ----------
        pose : array_like, shape (3,)
        encoding : str
            ``'bgr8'`` or ``'rgb8'`` (H, W, 3; the markers are grey, so both are equal) or
            ``'mono8'`` (H, W).

        Returns
        -------
        ndarray of uint8
        """
        if encoding not in ('bgr8', 'rgb8', 'mono8'):
            raise ValueError('render: encoding %r: expected bgr8, rgb8 or mono8' % (encoding,))
        img = self.degrade(self.render_gray(pose))
        if encoding == 'mono8':
            return img
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
