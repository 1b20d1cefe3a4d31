"""Live simulator node (executable simulator_node.py, node ``simulator``).

Drives a simulated run (:func:`simulator.simulate`) on the robot's topics as it happens, in
real time or faster (``~rate_scale``), instead of writing a bag (:mod:`sim_bag`; both use the
builders of :mod:`nodes.messages`):

* ``/odom`` (nav_msgs/Odometry, ``odom`` → ``base_link``, the world's odometry rate, 50 Hz):
  the TRUE pose and twist (the thesis' ground truth) and ``/tf`` ``odom`` → ``base_link``;
* camera, by ``~mode``:

  - ``detections``: ``/ar_detector/ar_markers`` as the bags have them — the simulator's
    detections (its camera bias and noise model) at the world's detection rate (15 Hz);
  - ``images``: ``image_raw`` + ``camera_info`` (remapped by the launch file to
    realsense2_camera's ``/camera/color/...``) at ``~image_rate``: the world's markers
    rendered by :class:`render.MarkerRenderer` with the thesis' camera scaled by
    ``~image_scale``; an ArUco detector (``detector:=opencv``) then makes the detections.
    The rendered geometry is exact: no camera bias (run the corrector with
    ``correction:=false``).

* ``/ground_truth/markers`` (latched): the world's marker map;
* ``/clock`` when ``/use_sim_time`` is true (``~publish_clock``): simulated time, stamps
  ``messages.SIM_T0 + t``; otherwise stamps are the wall time at the start plus ``t``.

When the run is over the robot stays parked (``~end_action`` ``hold``: odometry with zero
twist, the camera still running) or the node exits (``shutdown``).

Its rendering cost: ``docs/decisions.md`` ("The simulator").

ROS Parameters
--------------
~world : str (required)
    World YAML (``config/worlds/*.yaml``).
~seed : int, 0
    Seed of the detection noise (detections mode) and of the image noise (images mode).
~mode : str, 'detections'
    ``detections`` or ``images``.
~laps : int, 1
    Laps of the route; 0 = drive until ``~duration``.
~duration : float, 0.0
    Length of the run, s of simulated time; 0 = until the laps are done.
~rate_scale : float, 1.0
    Simulated seconds per wall second (> 1 needs ``/use_sim_time``).
~publish_clock : bool, default ``/use_sim_time``
~start_delay : float, 1.0
    Wall seconds between the subscribers being there and the start.
~wait_for_subscribers : bool, True
    Start only when ``/odom`` and the camera output (``image_raw`` or the detections) have
    a subscriber, or after ``~wait_timeout`` wall seconds (30).
~end_action : str, 'hold'
    ``hold`` or ``shutdown``.
~image_rate : float, 10.0
    Hz (images mode).
~image_scale : float, 0.5
    Image size / 1280x720 (K scaled with it).
~image_encoding : str, 'rgb8'
    ``rgb8`` (realsense2_camera's), ``bgr8`` or ``mono8``.
~image_noise : float, 2.0
    Gaussian pixel noise, grey levels.
~image_blur : float, 0.5
    Gaussian blur, px.
~odom_frame, ~base_frame : str, 'odom', 'base_link'
"""
import time

import numpy as np
import rospy
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from ar_markers_correction.sim import simulator
from ar_markers_correction.sim.camera_geometry import visibility
from ar_markers_correction.sim.sensor_model import invert_correction, sigma_model
from ar_markers_correction.sim.world import WorldError, load_world
from ar_markers_correction.nodes.image_conversion import numpy_to_image
from ar_markers_correction.vision.render import MarkerRenderer
from ar_markers_correction.nodes import params
from ar_markers_correction.nodes.ros_util import get_params
from ar_markers_correction.nodes.messages import (SIM_T0 as T0, detections_msg, odom_tf_msg,
                                                  truth_markers_msg, truth_odometry_msg)

DEFAULTS = params.SIMULATOR.defaults()
MODES = ('detections', 'images')
END_ACTIONS = ('hold', 'shutdown')


def camera_info_msg(camera, header):
    """sensor_msgs/CameraInfo of a :class:`render.PinholeCamera` (plumb_bob, no distortion)."""
    info = CameraInfo()
    info.header = header
    info.width, info.height = camera.width, camera.height
    info.distortion_model = 'plumb_bob'
    info.D = [0.0] * 5
    K = camera.K
    info.K = [float(v) for v in K.ravel()]
    info.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    P = np.zeros((3, 4))
    P[:, :3] = K
    info.P = [float(v) for v in P.ravel()]
    return info


def parked_detections(world, pose, rng, use_noise, use_bias):
    """Detections ``[(id, x, y, z)]`` of a robot standing at ``pose``: the simulator's
    visibility, bias and noise model (:func:`simulator.simulate`'s, without gross errors)."""
    seen, opt = visibility(pose, world.camera, world.marker_positions, world.marker_normals)
    idx = np.nonzero(seen)[0]
    if not len(idx):
        return []
    true = opt[idx]
    meas = true.copy()
    nm = world.noise
    if use_bias:
        meas[:, 0], meas[:, 2] = invert_correction(nm.poly_x, nm.poly_z, true[:, 0], true[:, 2])
    if use_noise:
        meas += rng.standard_normal(meas.shape) * sigma_model(nm, true)
    ids = world.marker_ids[idx]
    return [(int(i),) + tuple(float(c) for c in p) for i, p in zip(ids, meas)]


def check_params(cfg):
    """The run length ``(laps or None, duration or None)`` of the node's parameters ``cfg``.

    Raises
    ------
    ValueError
        When a parameter is missing or out of range (the message names it).
    """
    if not cfg['world']:
        raise ValueError('parameter ~world is required (a config/worlds/*.yaml file)')
    if cfg['mode'] not in MODES:
        raise ValueError('parameter ~mode = %r: expected one of %s'
                         % (cfg['mode'], ', '.join(MODES)))
    if cfg['end_action'] not in END_ACTIONS:
        raise ValueError('parameter ~end_action = %r: expected one of %s'
                         % (cfg['end_action'], ', '.join(END_ACTIONS)))
    if not cfg['rate_scale'] > 0.0:
        raise ValueError('parameter ~rate_scale = %r: expected > 0' % (cfg['rate_scale'],))
    if cfg['mode'] == 'images' and not cfg['image_rate'] > 0.0:
        raise ValueError('parameter ~image_rate = %r: expected > 0' % (cfg['image_rate'],))
    laps = int(cfg['laps']) if int(cfg['laps']) > 0 else None
    duration = float(cfg['duration']) if cfg['duration'] > 0 else None
    if laps is None and duration is None:
        raise ValueError('give ~laps > 0 or ~duration > 0')
    return laps, duration


class SimulatorNode(object):
    """All ROS contact of the live simulator; the run itself is :func:`simulator.simulate`."""

    def __init__(self):
        self.cfg = cfg = get_params(DEFAULTS)
        laps, duration = check_params(cfg)
        self.world = load_world(cfg['world'])
        self.images = cfg['mode'] == 'images'
        if self.images:
            self.world.detection_rate = float(cfg['image_rate'])
        self.run = simulator.simulate(self.world, seed=int(cfg['seed']), laps=laps,
                                      duration=duration)
        self.rng = np.random.default_rng(int(cfg['seed']) + 1)
        use_sim_time = bool(rospy.get_param('/use_sim_time', False))
        self.publish_clock = (use_sim_time if cfg['publish_clock'] is None
                              else bool(cfg['publish_clock']))
        if cfg['rate_scale'] != 1.0 and not self.publish_clock:
            rospy.logwarn('simulator: ~rate_scale %.2f without /clock: stamps run %.2f times '
                          'faster than the wall clock the other nodes use',
                          cfg['rate_scale'], cfg['rate_scale'])
        self.t0 = None                     # stamp offset, set at the start
        self.renderer = None
        if self.images:
            self.renderer = MarkerRenderer.from_world(
                self.world, scale=float(cfg['image_scale']), noise_sigma=float(cfg['image_noise']),
                blur_sigma=float(cfg['image_blur']), seed=int(cfg['seed']))
        self.camera_frame = self.world.camera.frame_id
        self.clock_pub = (rospy.Publisher('/clock', Clock, queue_size=10) if self.publish_clock
                          else None)
        self.odom_pub = rospy.Publisher('/odom', Odometry, queue_size=50)
        self.tf_pub = rospy.Publisher('/tf', TFMessage, queue_size=50)
        self.truth_pub = rospy.Publisher('/ground_truth/markers', MarkerArray, queue_size=1,
                                         latch=True)
        if self.images:
            self.image_pub = rospy.Publisher('image_raw', Image, queue_size=2)
            self.info_pub = rospy.Publisher('camera_info', CameraInfo, queue_size=2)
            self.camera_pub = self.image_pub
        else:
            self.det_pub = rospy.Publisher('/ar_detector/ar_markers', MarkerArray, queue_size=10)
            self.camera_pub = self.det_pub
        self.published = {'odom': 0, 'frames': 0, 'detections': 0}
        self.render_time = 0.0
        rospy.loginfo('simulator: %s, mode %s, %.1f s of driving (%s), rate x%.2f, %s',
                      self.world.name, cfg['mode'], self.run.t[-1], 'laps %s' % laps if laps else
                      'duration', cfg['rate_scale'], '/clock published' if self.publish_clock
                      else 'wall-clock stamps')

    # -- time --------------------------------------------------------------------------

    def stamp(self, t):
        return rospy.Time.from_sec(self.t0 + float(t))

    def _clock(self, t):
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=self.stamp(t)))

    def _wait_for_subscribers(self):
        """Publish the start time on /clock while waiting for the subscribers."""
        end = time.time() + float(self.cfg['wait_timeout'])
        while not rospy.is_shutdown() and self.cfg['wait_for_subscribers']:
            if (self.odom_pub.get_num_connections() > 0
                    and self.camera_pub.get_num_connections() > 0):
                break
            if time.time() > end:
                rospy.logwarn('simulator: no subscriber on %s or %s after %.0f s: starting anyway',
                              self.odom_pub.resolved_name, self.camera_pub.resolved_name,
                              self.cfg['wait_timeout'])
                break
            self._clock(0.0)
            time.sleep(0.1)
        end = time.time() + float(self.cfg['start_delay'])
        while not rospy.is_shutdown() and time.time() < end:
            self._clock(0.0)
            time.sleep(0.05)

    # -- outputs -----------------------------------------------------------------------

    def publish_odom(self, t, pose, twist):
        od = truth_odometry_msg(t, pose, twist)
        od.header.stamp = self.stamp(t)
        od.header.frame_id = self.cfg['odom_frame']
        od.child_frame_id = self.cfg['base_frame']
        self.odom_pub.publish(od)
        self.tf_pub.publish(odom_tf_msg(od))
        self.published['odom'] += 1

    def publish_camera(self, t, pose, detections):
        """One camera frame: a rendered image from ``pose``, or the given detections."""
        stamp = self.stamp(t)
        if self.images:
            t_r = time.time()
            img = self.renderer.render(pose, 'bgr8' if self.cfg['image_encoding'] == 'rgb8'
                                       else self.cfg['image_encoding'])
            if self.cfg['image_encoding'] == 'rgb8':
                img = img[:, :, ::-1]
            self.render_time += time.time() - t_r
            msg = numpy_to_image(img, self.cfg['image_encoding'], msg_cls=Image)
            msg.header.stamp = stamp
            msg.header.frame_id = self.camera_frame
            self.info_pub.publish(camera_info_msg(self.renderer.camera, msg.header))
            self.image_pub.publish(msg)
        else:
            arr = detections_msg(t, detections, self.camera_frame)
            for m in arr.markers:
                m.header.stamp = stamp
            self.det_pub.publish(arr)
            self.published['detections'] += len(detections)
        self.published['frames'] += 1

    # -- the loop ----------------------------------------------------------------------

    def _events(self):
        """``(t, kind, index)`` of the run in time order (odometry before a frame at a tie),
        then, with ``hold``, the parked robot forever."""
        run = self.run
        n_odom, n_frames = len(run.t), len(run.det_t)
        k = j = 0
        while k < n_odom or j < n_frames:
            if j >= n_frames or (k < n_odom and run.t[k] <= run.det_t[j]):
                yield float(run.t[k]), 'odom', k
                k += 1
            else:
                yield float(run.det_t[j]), 'frame', j
                j += 1
        if self.cfg['end_action'] != 'hold':
            return
        t_end = float(max(run.t[-1], run.det_t[-1] if n_frames else 0.0))
        odom_dt, frame_dt = 1.0 / self.world.odom_rate, 1.0 / self.world.detection_rate
        i = jj = 1
        while True:
            to, tf = t_end + i * odom_dt, t_end + jj * frame_dt
            if to <= tf:
                yield to, 'parked_odom', i
                i += 1
            else:
                yield tf, 'parked_frame', jj
                jj += 1

    def spin(self):
        self.truth_pub.publish(truth_markers_msg(0.0, self.run.marker_ids, self.run.marker_xyz))
        self.t0 = T0 if self.publish_clock else rospy.Time.now().to_sec()
        self._wait_for_subscribers()
        if not self.publish_clock:
            self.t0 = time.time()
        run = self.run
        final_pose = run.pose[-1]
        scale = float(self.cfg['rate_scale'])
        wall0 = time.time()
        done_logged = False
        for t, kind, i in self._events():
            if rospy.is_shutdown():
                break
            delay = wall0 + t / scale - time.time()
            if delay > 0.0:
                time.sleep(delay)
            elif delay < -1.0 and i % 100 == 0:
                rospy.logwarn_throttle(10.0, 'simulator: %.1f s behind the schedule (rate x%.2f '
                                       'too fast for this machine?)', -delay, scale)
            self._clock(t)
            if kind == 'odom':
                self.publish_odom(t, run.pose[i], run.twist[i])
            elif kind == 'frame':
                _, dets = run.frame(i)
                self.publish_camera(t, run.det_pose[i], dets)
            else:
                if not done_logged:
                    done_logged = True
                    self._log_done(t)
                if kind == 'parked_odom':
                    self.publish_odom(t, final_pose, (0.0, 0.0))
                else:
                    dets = [] if self.images else parked_detections(
                        self.world, final_pose, self.rng, run.meta['noise'], run.meta['bias'])
                    self.publish_camera(t, final_pose, dets)
        if not done_logged:
            self._log_done(float(run.t[-1]))
        if self.cfg['end_action'] == 'shutdown':
            rospy.signal_shutdown('simulated run finished')

    def _log_done(self, t):
        frames = max(self.published['frames'], 1)
        rospy.loginfo('simulator: run finished at t = %.1f s: %d odometry, %d camera frames%s%s',
                      t, self.published['odom'], self.published['frames'],
                      ', %d detections' % self.published['detections'] if not self.images else '',
                      ', rendering %.1f ms / frame' % (1000.0 * self.render_time / frames)
                      if self.images else '')


def main():
    rospy.init_node('simulator')
    try:
        node = SimulatorNode()
    except (ValueError, IOError, OSError, WorldError) as err:
        rospy.logfatal('simulator: %s', err)
        raise SystemExit(1)
    node.spin()
