"""Offline runner: a bag through the package's pipeline without a roscore, in stamp order.

The same cores the nodes wrap, through :class:`pipeline_runner.PipelineRunner`, and the same
message builders (``ekf_node.pose_msg``, ``ekf_node.landmark_array_msg``) process the input in the
order of the message stamps, many times faster than real time. The output bag has the topics
of a live replay (``/odom``, ``/odomNoise``, ``/correctedPosition``, ``/turtlebotEKF/pose``,
``/turtlebotEKF/map``, ``/ground_truth/markers``), so ``scripts/evaluate`` reads both alike.

Differences from a live replay (what the agreement test tolerates): live, a marker frame
reaches the EKF after the corrector's latency, possibly after newer odometry, and the pose
published after an update is the one at the newest odometry; the pipeline applies every
frame at its own stamp (see ``ekf_pipeline``), so the estimate is the same up to that
ordering. The camera mount is the static transform ``corrector.launch`` would publish (the
``cam_*`` args).

Stamps: each ``/turtlebotEKF/pose`` carries the time the estimate refers to, the odometry
message's stamp plus the EKF's ``odom_delay`` (0 but for command-driven robots such as
MRCLAM's, where the pose after a command stamped ``t`` is the pose at ``t + odom_delay``);
``turtlebotEKF.py`` stamps its poses the same way.

Smoothing (``smooth=True``, ``run_offline --smooth``): the EKF records its inputs and, at the
end of the bag, :meth:`ekf_pipeline.EkfSlamPipeline.smooth` re-estimates the whole run; the
output bag gets ``/turtlebotEKF/pose_smoothed`` (nav_msgs/Odometry, one per
``/turtlebotEKF/pose``, same stamps, the smoothed pose and its marginal covariance; twist
left zero) and ``/turtlebotEKF/map_smoothed`` (LandmarkArray), so that ``scripts/evaluate
--estimate-topic /turtlebotEKF/pose_smoothed --map-topic /turtlebotEKF/map_smoothed``
scores the smoothed run like the filter's.
"""
import numpy as np
import rosbag
import rospy
from nav_msgs.msg import Odometry

from ar_markers_correction.msg import BetterPoints, PointArray

from ar_markers_correction.nodes.ekf_node import landmark_array_msg, pose_msg, smoothed_map_msg
from ar_markers_correction.core.odom_noise import pose_covariance_6x6, twist_covariance_6x6
from ar_markers_correction.core.pipeline_runner import PipelineRunner
from ar_markers_correction.core.transforms import quaternion_to_yaw, yaw_to_quaternion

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


def run_bag(in_bag, out_bag=None, progress=None, odom_topic='/odom',
            markers_topic='/ar_detector/ar_markers', truth_topic='/ground_truth/markers',
            smooth=False, smoother_key_spacing=1.0, **runner_args):
    """Run the pipeline on ``in_bag``; write the outputs to ``out_bag`` when given.

    ``runner_args`` go to :class:`pipeline_runner.PipelineRunner` (seed, ekf_params,
    noise_params, correction, calibration_file, accepted_ids, max_range, mount_args, noise).

    Returns
    -------
    dict
        ``t`` (K,), ``pose`` (K, 3), ``cov`` (K, 3, 3) of the estimate after each odometry
        message (``t``: the stamps the poses carry, see the module docstring),
        ``landmarks`` (the final ``EkfSlamPipeline.landmarks()``), ``counters``; with
        ``smooth``: ``smoothed``, the :class:`smoother.SmoothedRun`, and ``smoothed_pose``,
        ``smoothed_cov`` at ``t``.
    """
    runner = PipelineRunner(history=smooth, **runner_args)
    delay = rospy.Duration.from_sec(float(runner.ekf.params['odom_delay']))
    sigma = runner.noise_params
    twist_cov = [float(v) for v in twist_covariance_6x6(sigma['sigma_v'], sigma['sigma_w'])]
    items = _input_messages(in_bag, odom_topic, markers_topic, truth_topic)
    out = rosbag.Bag(out_bag, 'w') if out_bag else None
    ts, poses, covs, ekf_t, stamps = [], [], [], [], []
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
                noisy, status = runner.odom(
                    stamp, msg.twist.twist.linear.x, msg.twist.twist.angular.z,
                    (msg.pose.pose.position.x, msg.pose.pose.position.y,
                     quaternion_to_yaw((q.x, q.y, q.z, q.w))))
                if noisy is None or status not in ('ok', 'first', 'reset'):
                    continue
                pose, cov = runner.ekf.pose()
                ts.append(stamp + delay.to_sec())
                poses.append(pose)
                covs.append(cov)
                ekf_t.append(runner.ekf.t_odom)
                stamps.append(msg.header.stamp + delay)
                if out:
                    t = msg.header.stamp
                    applied = [s for s, res in runner.ekf.frames_applied if res == 'ok']
                    if applied:
                        st = rospy.Time.from_sec(applied[-1])
                        out.write('/turtlebotEKF/map', landmark_array_msg(st, 'map', runner.ekf), t)
                    out.write(odom_topic, msg, t)
                    out.write('/odomNoise', _noisy_msg(msg, noisy, twist_cov), t)
                    out.write('/turtlebotEKF/pose', pose_msg(t + delay, 'map', 'base_link', pose,
                                                             cov, *runner.ekf.velocity_estimate()),
                              t)
                continue
            # a marker frame, through the corrector as dataGetter.py does it
            corrected = runner.correct([(m.id, m.pose.position.x, m.pose.position.y,
                                         m.pose.position.z) for m in msg.markers])
            if not corrected:
                continue
            mstamp = msg.markers[0].header.stamp
            status = runner.frame(stamp, corrected)
            if out:
                points = PointArray()
                points.points = [_point_msg(m, mstamp) for m in corrected]
                out.write('/correctedPosition', points, mstamp)
                if status == 'ok':
                    out.write('/turtlebotEKF/map', landmark_array_msg(mstamp, 'map', runner.ekf),
                              mstamp)
        res = {'t': np.array(ts), 'pose': np.array(poses), 'cov': np.array(covs),
               'landmarks': runner.ekf.landmarks(), 'counters': dict(runner.ekf.counters)}
        if smooth and len(ts):
            run = runner.ekf.smooth(smoother_key_spacing)
            sp, sc = run.poses_at(ekf_t)
            res.update(smoothed=run, smoothed_pose=sp, smoothed_cov=sc)
            if out:
                zero = (np.zeros(3), np.zeros((3, 3)))
                for st, p, c in zip(stamps, sp, sc):
                    out.write('/turtlebotEKF/pose_smoothed',
                              pose_msg(st, 'map', 'base_link', p, c, *zero), st)
                last = stamps[-1]
                out.write('/turtlebotEKF/map_smoothed', smoothed_map_msg(last, 'map', run), last)
    finally:
        if out:
            out.close()
    if progress is not None:
        progress(1.0)
    return res


def _noisy_msg(msg, noisy, twist_cov):
    pose, cov, v, w = noisy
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
