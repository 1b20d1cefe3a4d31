"""ROS wrapper of the odometry noise injector (node ``odomNoise``, executable odomNoise.py).

ROS Parameters (defaults in ``config/odom_noise.yaml``)
------------------------------------------------------
~sigma_v : float, 0.07
    Std dev (m/s) of the Gaussian noise added to the forward speed.
~sigma_w : float, 0.06
    Std dev (rad/s) of the Gaussian noise added to the yaw rate.
~seed : int, -1
    Random seed; -1 draws a fresh one (logged, so the run can be repeated).
~max_dt : float, 0.1
    Cap (s) of one integration step; dt comes from the message stamps.
~frame_id : str, 'odom_noise'
~child_frame_id : str, 'base_link'
~start_at_first_odom : bool, True
    Start the noisy pose at the pose of the first /odom message (after a reset too) instead
    of the origin: on a Kobuki both are 0; with a simulator or a bag that starts mid-run the
    noisy odometry and the truth then start together, as in the thesis' figures.
~reset_jump : float, 1.0
    A stamp jump backwards larger than this (s) restarts the integration (bag looped); a
    smaller one is an out-of-order message: dropped and counted.

Subscribers
-----------
/odom (nav_msgs/Odometry): the Kobuki's (or the simulator's) odometry, the truth here.

Publishers
----------
/diagnostics (diagnostic_msgs/DiagnosticArray), 1 Hz
    Its counters: messages, resets, capped steps, seed, dropped by reason;
    WARN while something is being dropped. The /odom input (``input_monitor``): ERROR while
    every message is refused, WARN on refusals, sequence gaps (lost messages) and a rate
    below ``~odom_rate_min``; its rate and stamp delay. Latency (``latency_monitor``): p50 /
    p99 / max of an /odom stamp to its /odomNoise over the last ``~latency_window`` (int,
    500) messages.
/odomNoise (nav_msgs/Odometry)
    The noisy twist (covariance diag(σv², -, -, -, -, σw²)) and the pose integrated from it,
    with the covariance propagated from the injected noise, in ``~frame_id``.
"""
import random

import rospy
from nav_msgs.msg import Odometry

from ar_markers_correction.core.odom_noise import OPTIONS as injector_options
from ar_markers_correction.core.odom_noise import NoisyOdometry, twist_covariance
from ar_markers_correction.core.options import combine
from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.nodes.ros_util import Diagnostics, DropCounter, get_params
from ar_markers_correction.core.transforms import planar_covariance_6x6, quaternion_to_yaw
from ar_markers_correction.nodes import params
from ar_markers_correction.nodes.input_monitor import InputMonitor
from ar_markers_correction.nodes.latency_monitor import LatencyMonitor
from ar_markers_correction.nodes.messages import noisy_odometry_msg

OPTIONS = params.ODOM_NOISE_NODE
DEFAULTS = combine('odomNoise', injector_options, OPTIONS).defaults()
#: The latency stage on /diagnostics: an /odom stamp to its /odomNoise.
LATENCY_STAGE = 'odom stamp to odomNoise'
#: Why a message was dropped (``%s``: the last accepted stamp).
DROP_TEXT = {
    Status.STALE: 'older than the last one (%s s)',
    Status.NON_FINITE: 'non-finite twist or stamp, or a non-finite pose as the origin (%s)',
    Status.IMPLAUSIBLE: 'twist beyond max_linear_speed / max_angular_speed (%s)',
    Status.ZERO_STAMP: 'zero stamp after non-zero ones (last %s s)',
    Status.FUTURE: 'stamp too far ahead of the last one (%s s)',
}


class OdomNoiseNode(object):
    """All ROS contact of the noise injector; the maths is in :class:`OdomNoiseInjector`."""

    def __init__(self):
        self.cfg = get_params(DEFAULTS)
        seed = int(self.cfg['seed'])
        if seed < 0:
            seed = random.SystemRandom().randrange(2 ** 31)
        self.seed = seed
        self.noisy = NoisyOdometry(self.cfg['sigma_v'], self.cfg['sigma_w'], seed,
                                   self.cfg['max_dt'], self.cfg['reset_jump'],
                                   self.cfg['start_at_first_odom'], limits=self.cfg)
        self.injector = self.noisy.injector
        self.drops = DropCounter('odomNoise')
        self.twist_cov = planar_covariance_6x6(
            twist_covariance(self.cfg['sigma_v'], self.cfg['sigma_w']), 0.0)
        self.pub = rospy.Publisher('/odomNoise', Odometry, queue_size=50)
        self.diagnostics = Diagnostics('odomNoise', lambda: {
            'messages': self.injector.steps, 'resets': self.injector.resets,
            'capped steps': self.injector.capped, 'seed': self.seed}, self.drops)
        self.monitor = InputMonitor([('/odom', self.cfg['odom_rate_min'])],
                                    self.cfg['max_clock_lead'], self.cfg['max_stamp_delay'])
        self.latency = LatencyMonitor((LATENCY_STAGE,), self.cfg['latency_window'],
                                      self.monitor.updater)
        self.sub = rospy.Subscriber('/odom', Odometry, self.on_odom, queue_size=100)
        rospy.loginfo('odomNoise: sigma_v %.3f m/s, sigma_w %.3f rad/s, seed %d',
                      self.cfg['sigma_v'], self.cfg['sigma_w'], seed)

    def on_odom(self, msg):
        t = msg.header.stamp.to_sec()
        if self.monitor.receive('/odom', msg, msg.header.stamp, msg.header.seq):
            return
        q = msg.pose.pose.orientation
        last = self.noisy.injector.last_stamp
        status, step, pose, cov = self.noisy.process(
            t, msg.twist.twist.linear.x, msg.twist.twist.angular.z,
            (msg.pose.pose.position.x, msg.pose.pose.position.y,
             quaternion_to_yaw((q.x, q.y, q.z, q.w))))
        if status not in (Status.OK, Status.RESET):
            self.monitor.refuse('/odom', status.value)
            self.drops.count(status.value, '/odom at %.3f s: %s: dropped'
                             % (t, DROP_TEXT[status] % last))
            return
        self.monitor.use('/odom')
        if status is Status.RESET:
            rospy.logwarn('odomNoise: stamps jumped back %.1f s (bag restarted?): integration '
                          'restarted at the pose of this message', last - t)
        self.pub.publish(noisy_odometry_msg(msg.header.stamp, self.cfg['frame_id'],
                                            self.cfg['child_frame_id'], pose, cov, step.v,
                                            step.w, self.twist_cov))
        self.latency.since(LATENCY_STAGE, msg.header.stamp)

    def spin(self):
        rospy.spin()
        rospy.loginfo('odomNoise: %d messages, %d resets, %d capped steps; dropped: %s',
                      self.injector.steps, self.injector.resets, self.injector.capped,
                      self.drops.summary())


def main():
    rospy.init_node('odomNoise')
    try:
        node = OdomNoiseNode()
    except ValueError as err:
        rospy.logfatal('odomNoise: %s', err)
        raise SystemExit(1)
    node.spin()
