"""ROS-free simulator of a TurtleBot 2 driving a closed route among ArUco markers.

:func:`simulate` produces what the robot would have recorded on one of the thesis' two
test environments (a :class:`~ar_markers_correction.sim.world.World`, from
``config/worlds/*.yaml``), as a :class:`SimRun`:

* the TRUE trajectory at the odometry rate (stamps, pose ``[x, y, yaw]`` in the
  world frame, twist ``[v, w]`` in the robot frame), from the differential-drive
  pure-pursuit route follower of :mod:`~ar_markers_correction.sim.route`;
* detection frames at the detection rate: for every frame, the markers inside
  the camera's field of view, range and viewing-angle limits
  (:func:`~ar_markers_correction.sim.camera_geometry.visibility`), with their
  position in the camera OPTICAL frame (x right, y down, z forward, metres),
  both TRUE and MEASURED.

The measurement of the "real" world reproduces the RealSense error the thesis measured: the
inverse of its correction surfaces, then Gaussian noise of its standard-deviation model
(:mod:`~ar_markers_correction.sim.sensor_model`).  The Gazebo world has neither bias nor
noise (as in the thesis).  Optional gross errors (off by default): outliers (a genuine
detection with an extra isotropic error) and false detections (an id reported where there
is no marker), both flagged in ``SimRun.det_flag``.

Everything here uses numpy and PyYAML only; no rospy.  Randomness comes from
``np.random.default_rng`` generators spawned from ``np.random.SeedSequence(seed)`` (one for
the noise, one for the outliers, one for the false detections), so the same seed gives an
identical run.

Examples
--------
>>> from ar_markers_correction.sim.world import load_world
>>> world = load_world('config/worlds/cirs_real.yaml')      # doctest: +SKIP
>>> run = simulate(world, seed=1)                           # doctest: +SKIP
>>> for stamp, dets in run.frames():                        # doctest: +SKIP
...     for marker_id, x, y, z in dets:
...         pass
"""

import math
import os
from collections import OrderedDict

import numpy as np
import yaml

from ar_markers_correction.sim.camera_geometry import camera_mount_matrix, visibility
from ar_markers_correction.sim.route import follow_route, pose_at
from ar_markers_correction.sim.sensor_model import invert_correction, sigma_model

__all__ = ['simulate', 'SimRun', 'FLAG_TRUE', 'FLAG_OUTLIER', 'FLAG_FALSE']

#: ``SimRun.det_flag`` value of a genuine detection.
FLAG_TRUE = 0
#: ``SimRun.det_flag`` value of a genuine detection whose measurement is an outlier.
FLAG_OUTLIER = 1
#: ``SimRun.det_flag`` value of a false detection (no marker there).
FLAG_FALSE = 2


class SimRun(object):
    """Result of :func:`simulate`: true trajectory and detection frames.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Odometry stamps, s (from 0, at ``odom_rate``).
    pose : ndarray, shape (N, 3)
        TRUE ``[x, y, yaw]`` of ``base_link`` in the world frame (yaw unwrapped).
    twist : ndarray, shape (N, 2)
        TRUE ``[v, w]`` (m/s, rad/s) in ``base_link``, constant from ``t[k]`` to ``t[k+1]``.
    det_t : ndarray, shape (F,)
        Detection frame stamps, s (at ``detection_rate``; every frame, even empty ones).
    det_pose : ndarray, shape (F, 3)
        TRUE robot pose at each frame stamp.
    det_frame : ndarray of int, shape (D,)
        Frame index of each detection (non-decreasing).
    det_id : ndarray of int, shape (D,)
        Marker id of each detection.
    det_xyz : ndarray, shape (D, 3)
        MEASURED optical position (bias, noise, outliers applied), m.
    det_true_xyz : ndarray, shape (D, 3)
        TRUE optical position (for a false detection: the position it was reported at).
    det_flag : ndarray of int, shape (D,)
        ``FLAG_TRUE``, ``FLAG_OUTLIER`` or ``FLAG_FALSE``.
    marker_ids : ndarray of int, shape (M,)
    marker_xyz : ndarray, shape (M, 3)
        The world's markers (ground-truth map), m.
    camera_T : ndarray, shape (4, 4)
        ``base_link <- optical`` transform (see
        :func:`~ar_markers_correction.sim.camera_geometry.camera_mount_matrix`).
    meta : dict
        ``world, source, seed, laps, duration, bias, noise, outlier_probability,
        false_rate, odom_rate, detection_rate, route_length, lap_done, frame_id,
        camera_frame_id``.
    """

    _ARRAYS = ('t', 'pose', 'twist', 'det_t', 'det_pose', 'det_frame', 'det_id', 'det_xyz',
               'det_true_xyz', 'det_flag', 'marker_ids', 'marker_xyz', 'camera_T')

    def __init__(self, **kwargs):
        for name in self._ARRAYS:
            setattr(self, name, np.asarray(kwargs.pop(name)))
        self.meta = dict(kwargs.pop('meta', {}))
        if kwargs:
            raise TypeError('SimRun: unexpected fields %r' % sorted(kwargs))

    @property
    def x(self):
        """ndarray, shape (N,): true x, m."""
        return self.pose[:, 0]

    @property
    def y(self):
        """ndarray, shape (N,): true y, m."""
        return self.pose[:, 1]

    @property
    def yaw(self):
        """ndarray, shape (N,): true yaw (unwrapped), rad."""
        return self.pose[:, 2]

    @property
    def v(self):
        """ndarray, shape (N,): true linear speed, m/s."""
        return self.twist[:, 0]

    @property
    def w(self):
        """ndarray, shape (N,): true angular speed, rad/s."""
        return self.twist[:, 1]

    def frame(self, k):
        """Detections of frame ``k``.

        Returns
        -------
        stamp : float
        detections : list of (int, float, float, float)
            ``(id, x, y, z)`` measured, optical frame.
        """
        lo, hi = np.searchsorted(self.det_frame, [k, k + 1])
        return float(self.det_t[k]), [
            (int(self.det_id[i]),) + tuple(float(c) for c in self.det_xyz[i])
            for i in range(lo, hi)]

    def frames(self):
        """Iterate ``(stamp, [(id, x, y, z), ...])`` over every detection frame."""
        for k in range(len(self.det_t)):
            yield self.frame(k)

    def detection_counts(self, genuine_only=True):
        """Number of detections per marker id.

        Returns
        -------
        OrderedDict
            ``{id: count}`` for every marker of the world (0 if never seen), in the
            world's order, plus false-detection ids when ``genuine_only`` is False.
        """
        mask = self.det_flag != FLAG_FALSE if genuine_only else np.ones(len(self.det_id), bool)
        counts = OrderedDict((int(i), 0) for i in self.marker_ids)
        ids, n = np.unique(self.det_id[mask], return_counts=True)
        for i, c in zip(ids, n):
            counts[int(i)] = int(c)
        return counts

    def to_dict(self):
        """All arrays plus ``meta`` (a dict), the format :meth:`from_dict` reads."""
        d = dict((name, getattr(self, name)) for name in self._ARRAYS)
        d['meta'] = dict(self.meta)
        return d

    @classmethod
    def from_dict(cls, d):
        """Rebuild a run from :meth:`to_dict` output."""
        return cls(**dict(d))

    def save(self, path):
        """Write the run to ``path`` as a compressed ``.npz`` (``meta`` stored as YAML)."""
        d = dict((name, getattr(self, name)) for name in self._ARRAYS)
        d['meta_yaml'] = np.array(yaml.safe_dump(self.meta, default_flow_style=False))
        np.savez_compressed(path, **d)

    @classmethod
    def load(cls, path):
        """Read a run written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as z:
            d = dict((name, z[name]) for name in cls._ARRAYS)
            d['meta'] = yaml.safe_load(str(z['meta_yaml']))
        return cls(**d)

    def __repr__(self):
        return 'SimRun(world=%r, seed=%r, %.1f s, %d odom, %d frames, %d detections)' % (
            self.meta.get('world'), self.meta.get('seed'), self.t[-1] if len(self.t) else 0.0,
            len(self.t), len(self.det_t), len(self.det_id))


def _genuine_detections(world, det_pose):
    """``(det_frame, det_id, true_xyz)`` of every marker seen from each frame's pose, in
    frame order and, within a frame, in the world's marker order."""
    positions = world.marker_positions
    normals = world.marker_normals
    ids = world.marker_ids
    frames, det_id, true_xyz = [], [], []
    for k in range(len(det_pose)):
        seen, opt = visibility(det_pose[k], world.camera, positions, normals)
        for i in np.nonzero(seen)[0]:
            frames.append(k)
            det_id.append(ids[i])
            true_xyz.append(opt[i])
    return (np.array(frames, dtype=int), np.array(det_id, dtype=int),
            np.array(true_xyz, dtype=float).reshape(-1, 3))


def _measure(nm, true_xyz, use_bias, use_noise, p_out, rng_noise, rng_out):
    """``(meas, flags)``: the measured positions of the genuine detections (bias, then noise
    drawn from ``rng_noise``, then outliers drawn from ``rng_out``) and their flags."""
    meas = true_xyz.copy()
    if use_bias and len(meas):
        meas[:, 0], meas[:, 2] = invert_correction(nm.poly_x, nm.poly_z,
                                                   true_xyz[:, 0], true_xyz[:, 2])
    if use_noise and len(meas):
        meas += rng_noise.standard_normal(meas.shape) * sigma_model(nm, true_xyz)
    flags = np.zeros(len(meas), dtype=int)
    if p_out > 0.0 and len(meas):
        hit = rng_out.random(len(meas)) < p_out
        meas[hit] += rng_out.standard_normal((int(hit.sum()), 3)) * nm.outlier_sigma
        flags[hit] = FLAG_OUTLIER
    return meas, flags


def _false_detections(cam, nm, rng, n_frames, p_false):
    """``(frames, ids, xyz)`` of the false detections: one per frame with probability
    ``p_false``, uniform in range and bearing within the field of view (``None``: none)."""
    ghost_frames = np.nonzero(rng.random(n_frames) < p_false)[0]
    if not len(ghost_frames):
        return None
    g = len(ghost_frames)
    half = 0.5 * cam.fov_horizontal
    r = rng.uniform(max(cam.min_range, 0.3), cam.max_range, g)
    bearing = rng.uniform(-half, half, g)
    x, z = r * np.sin(bearing), r * np.cos(bearing)
    y = rng.uniform(-0.1, 0.1, g)
    gid = np.array([nm.false_ids[i] for i in rng.integers(0, len(nm.false_ids), g)], dtype=int)
    return ghost_frames, gid, np.column_stack([x, y, z])


def _merge_false(dets, ghosts):
    """``dets`` (det_frame, det_id, true_xyz, meas, flags) with the false detections
    ``ghosts`` (:func:`_false_detections`) added, stably sorted by frame."""
    det_frame, det_id, true_xyz, meas, flags = dets
    ghost_frames, gid, ghost = ghosts
    det_frame = np.concatenate([det_frame, ghost_frames])
    det_id = np.concatenate([det_id, gid])
    true_xyz = np.vstack([true_xyz, ghost])
    meas = np.vstack([meas, ghost])
    flags = np.concatenate([flags, np.full(len(gid), FLAG_FALSE, dtype=int)])
    order = np.argsort(det_frame, kind='mergesort')
    return det_frame[order], det_id[order], true_xyz[order], meas[order], flags[order]


def _meta(world, seed, laps, duration, switches, lap_done):
    """``SimRun.meta``; ``switches`` is ``(bias, noise, outlier_probability, false_rate)``."""
    use_bias, use_noise, p_out, p_false = switches
    return {
        'world': world.name, 'source': os.path.basename(str(world.source)),
        'seed': int(seed), 'laps': None if laps is None else int(laps),
        'duration': None if duration is None else float(duration),
        'bias': bool(use_bias), 'noise': bool(use_noise),
        'outlier_probability': float(p_out), 'false_rate': float(p_false),
        'odom_rate': world.odom_rate, 'detection_rate': world.detection_rate,
        'route_length': world.route_length(),
        'lap_done': None if math.isnan(lap_done) else float(lap_done),
        'frame_id': world.frame_id, 'camera_frame_id': world.camera.frame_id,
    }


def simulate(world, seed=0, duration=None, laps=1, noise=None, bias=None,
             outlier_probability=None, false_rate=None):
    """Simulate a run on ``world``.

    Parameters
    ----------
    world : World
    seed : int
        Seed of the ``np.random.SeedSequence`` of the measurement errors (the trajectory
        and the true detections are deterministic).
    duration : float or None
        Length of the run, s (see :func:`~ar_markers_correction.sim.route.follow_route`).
    laps : int or None
        Laps of the route to drive.
    noise, bias : bool or None
        Override the world's Gaussian-noise / camera-bias switches (``None``: keep).
    outlier_probability, false_rate : float or None
        Override the world's outlier probability per detection and false-detection
        probability per frame (``None``: keep; both 0 in the bundled worlds).

    Returns
    -------
    SimRun
    """
    nm = world.noise
    switches = (nm.bias if bias is None else bool(bias),
                nm.noise if noise is None else bool(noise),
                nm.outlier_probability if outlier_probability is None
                else float(outlier_probability),
                nm.false_rate if false_rate is None else float(false_rate))
    use_bias, use_noise, p_out, p_false = switches

    t, pose, twist, lap_done = follow_route(world, laps=laps, duration=duration)
    n_frames = int(math.floor(float(t[-1]) * world.detection_rate + 1e-9)) + 1
    det_t = np.arange(n_frames) / world.detection_rate
    det_pose = pose_at(t, pose, twist, det_t, world.odom_rate)
    det_frame, det_id, true_xyz = _genuine_detections(world, det_pose)

    ss = np.random.SeedSequence(seed)
    rng_noise, rng_out, rng_false = [np.random.default_rng(s) for s in ss.spawn(3)]
    meas, flags = _measure(nm, true_xyz, use_bias, use_noise, p_out, rng_noise, rng_out)
    dets = (det_frame, det_id, true_xyz, meas, flags)
    if p_false > 0.0:
        ghosts = _false_detections(world.camera, nm, rng_false, n_frames, p_false)
        if ghosts is not None:
            dets = _merge_false(dets, ghosts)
    det_frame, det_id, true_xyz, meas, flags = dets

    return SimRun(t=t, pose=pose, twist=twist, det_t=det_t, det_pose=det_pose,
                  det_frame=det_frame, det_id=det_id, det_xyz=meas, det_true_xyz=true_xyz,
                  det_flag=flags, marker_ids=world.marker_ids, marker_xyz=world.marker_positions,
                  camera_T=camera_mount_matrix(world.camera),
                  meta=_meta(world, seed, laps, duration, switches, lap_done))
