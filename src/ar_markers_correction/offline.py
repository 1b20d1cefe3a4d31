"""Offline runner: a bag through the package's pipeline without a roscore, in stamp order.

The same cores the nodes wrap (:class:`odom_noise.NoisyOdometry`, :class:`corrector.
MarkerCorrector` with :func:`corrector.transform_marker`, :class:`ekf_pipeline.
EkfSlamPipeline`) and the same message builders (``ekf_node.pose_msg``,
``ekf_node.landmark_array_msg``, ``ekf_node.markers_from_points``) process the input in the
order of the message stamps, many times faster than real time. The output bag has the topics
of a live replay (``/odom``, ``/odomNoise``, ``/correctedPosition``, ``/turtlebotEKF/pose``,
``/turtlebotEKF/map``, ``/ground_truth/markers``), so ``scripts/evaluate`` reads both alike.

Differences from a live replay (what the agreement test tolerates): live, a marker frame
reaches the EKF after the corrector's latency, possibly after newer odometry, and the pose
published after an update is the one at the newest odometry; the pipeline applies every
frame at its own stamp (see ``ekf_pipeline``), so the estimate is the same up to that
ordering. The camera mount is the static transform ``corrector.launch`` would publish (the
``cam_*`` args).
"""
import math

import numpy as np
import rosbag
import rospy
from ar_markers_correction.msg import BetterPoints, PointArray

from .calibration import CalibrationModel
from .corrector import MarkerCorrector, transform_marker
from .ekf_node import landmark_array_msg, markers_from_points, pose_msg
from .ekf_pipeline import EkfSlamPipeline
from .odom_noise import NoisyOdometry, pose_covariance_6x6, twist_covariance_6x6
from .transforms import quaternion_to_yaw, yaw_to_quaternion

MOUNT_DEFAULTS = {'cam_x': 0.10, 'cam_y': 0.0, 'cam_z': 0.20, 'cam_yaw': -math.pi / 2,
                  'cam_pitch': 0.0, 'cam_roll': -math.pi / 2}


def mount_transform(args=None):
    """(R, t) of base_link ← camera_aruco from static_transform_publisher's yaw/pitch/roll."""
    a = dict(MOUNT_DEFAULTS)
    a.update(args or {})
    cy, sy = math.cos(a['cam_yaw']), math.sin(a['cam_yaw'])
    cp, sp = math.cos(a['cam_pitch']), math.sin(a['cam_pitch'])
    cr, sr = math.cos(a['cam_roll']), math.sin(a['cam_roll'])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    Ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    Rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz.dot(Ry).dot(Rx), np.array([a['cam_x'], a['cam_y'], a['cam_z']], dtype=float)


def _input_messages(bag_path, odom_topic, markers_topic, truth_topic):
    """Input messages sorted by stamp; at equal stamps odometry goes first (as live)."""
    items = []
    with rosbag.Bag(bag_path) as bag:
        for topic, msg, t in bag.read_messages([odom_topic, markers_topic, truth_topic]):
            if topic == markers_topic:
                if not msg.markers:
                    continue
                stamp, order = msg.markers[0].header.stamp, 1
            elif topic == odom_topic:
                stamp, order = msg.header.stamp, 0
            else:
                stamp, order = t, -1
            items.append((stamp.to_sec(), order, len(items), topic, msg))
    items.sort(key=lambda it: it[:3])
    return items


def run_bag(in_bag, out_bag=None, seed=1, ekf_params=None, noise_params=None,
            correction=True, calibration_file='', accepted_ids=None, max_range=4.5,
            mount_args=None, noise=True, progress=None, odom_topic='/odom',
            markers_topic='/ar_detector/ar_markers', truth_topic='/ground_truth/markers'):
    """Run the pipeline on ``in_bag``; write the outputs to ``out_bag`` when given.

    Returns
    -------
    dict
        ``t`` (K,), ``pose`` (K, 3), ``cov`` (K, 3, 3) of the estimate after each odometry
        message, ``landmarks`` (the final ``pipeline.landmarks()``), ``counters``.
    """
    model = (CalibrationModel.from_yaml(calibration_file) if calibration_file
             else CalibrationModel.thesis_default())
    if not correction:
        model = CalibrationModel.identity(model.polyX_dev, model.polyZ_dev, model.sigma_y,
                                          model.sigma_floor)
    corrector = MarkerCorrector(model, accepted_ids or (16, 17, 18, 19, 20, 21, 22, 23),
                                max_range)
    R, tvec = mount_transform(mount_args)
    nparams = {'sigma_v': 0.07, 'sigma_w': 0.06, 'max_dt': 0.1, 'reset_jump': 1.0,
               'start_at_first_odom': True}
    nparams.update(noise_params or {})
    noisy = NoisyOdometry(nparams['sigma_v'], nparams['sigma_w'], seed, nparams['max_dt'],
                          nparams['reset_jump'], nparams['start_at_first_odom'])
    twist_cov = [float(v) for v in twist_covariance_6x6(nparams['sigma_v'], nparams['sigma_w'])]
    pipe = EkfSlamPipeline(ekf_params)
    items = _input_messages(in_bag, odom_topic, markers_topic, truth_topic)
    out = rosbag.Bag(out_bag, 'w') if out_bag else None
    ts, poses, covs = [], [], []
    try:
        for k, (stamp, _, _, topic, msg) in enumerate(items):
            if progress is not None and k % 500 == 0:
                progress(k / float(max(1, len(items))))
            if topic == truth_topic:
                if out:
                    out.write(topic, msg, rospy.Time.from_sec(stamp))
                continue
            if topic == odom_topic:
                q = msg.pose.pose.orientation
                odom_pose = (msg.pose.pose.position.x, msg.pose.pose.position.y,
                             quaternion_to_yaw((q.x, q.y, q.z, q.w)))
                if noise:
                    status, step, npose, ncov = noisy.process(
                        stamp, msg.twist.twist.linear.x, msg.twist.twist.angular.z, odom_pose)
                    if step is None:
                        continue
                    nmsg = _noisy_msg(msg, npose, ncov, step.v, step.w, twist_cov)
                else:
                    nmsg = msg
                tw = nmsg.twist.twist
                nq = nmsg.pose.pose.orientation
                status = pipe.on_odom(stamp, [tw.linear.x, tw.linear.y, tw.angular.z],
                                      (nmsg.pose.pose.position.x, nmsg.pose.pose.position.y,
                                       quaternion_to_yaw((nq.x, nq.y, nq.z, nq.w))))
                if status not in ('ok', 'first', 'reset'):
                    continue
                pose, cov = pipe.pose()
                ts.append(stamp)
                poses.append(pose)
                covs.append(cov)
                if out:
                    t = msg.header.stamp
                    out.write(odom_topic, msg, t)
                    out.write('/odomNoise', nmsg, t)
                    out.write('/turtlebotEKF/pose', pose_msg(t, 'map', 'base_link', pose, cov,
                                                             *pipe.velocity_estimate()), t)
                continue
            # a marker frame, through the corrector as dataGetter.py does it
            points = PointArray()
            for m in msg.markers:
                p = m.pose.position
                accepted = corrector.process([(m.id, p.x, p.y, p.z)])
                if accepted:
                    moved, _ = transform_marker(accepted[0], R, tvec)
                    points.points.append(_point_msg(moved, m.header.stamp))
            if not points.points:
                continue
            mstamp = points.points[0].position.header.stamp
            markers, _ = markers_from_points(points, 'base_link')
            status = pipe.on_markers(stamp, markers)
            if out:
                out.write('/correctedPosition', points, mstamp)
                if status == 'ok':
                    out.write('/turtlebotEKF/map', landmark_array_msg(mstamp, 'map', pipe), mstamp)
    finally:
        if out:
            out.close()
    if progress is not None:
        progress(1.0)
    return {'t': np.array(ts), 'pose': np.array(poses), 'cov': np.array(covs),
            'landmarks': pipe.landmarks(), 'counters': dict(pipe.counters)}


def _noisy_msg(msg, pose, cov, v, w, twist_cov):
    from nav_msgs.msg import Odometry
    out = Odometry()
    out.header.stamp = msg.header.stamp
    out.header.frame_id = 'odom_noise'
    out.child_frame_id = 'base_link'
    out.pose.pose.position.x, out.pose.pose.position.y = float(pose[0]), float(pose[1])
    o = out.pose.pose.orientation
    o.x, o.y, o.z, o.w = yaw_to_quaternion(pose[2])
    out.pose.covariance = [float(c) for c in pose_covariance_6x6(cov)]
    out.twist.twist.linear.x = v
    out.twist.twist.angular.z = w
    out.twist.covariance = twist_cov
    return out


def _point_msg(marker, stamp):
    bp = BetterPoints()
    bp.id = int(marker.id)
    for field, vec in ((bp.position, marker.position), (bp.deviation, marker.deviation)):
        field.header.stamp = stamp
        field.header.frame_id = 'base_link'
        field.point.x, field.point.y, field.point.z = [float(c) for c in vec]
    return bp
