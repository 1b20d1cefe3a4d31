"""The lost-robot policy: when a whole frame of known landmarks fails the gate, blame the
robot.

After a stretch of bad odometry (a slip, a collision, a long turn without landmarks) the
robot's covariance is too small and every sighting fails the χ² gate: the filter would never
recover. With ``lost_robot_inflation`` = α > 0 (:class:`InflateRobot`), when every sighting
of a frame with at least ``lost_robot_min_markers`` known landmarks is gated, ``α·P_rr`` is
added to the robot block of P (extra process noise: P stays positive semi-definite) and the
frame is tried again, at most ``lost_robot_max_tries`` times and never beyond the σ of
``lost_robot_max_sigma``. A gross outlier of one landmark does not trigger it while another
landmark of the frame passes. Measured on MRCLAM: ``docs/decisions.md``.
"""
import math

import numpy as np

from ar_markers_correction.core.options import OptionTable, option
from ar_markers_correction.filters.ekf import GATED

OPTIONS = OptionTable('lost robot', [
    option('lost_robot_inflation', 0.0,
           'α: P_rr += α·P_rr when a whole frame is gated (0 = off)', group='lost robot'),
    option('lost_robot_min_markers', 2, '... for a frame of at least this many known landmarks',
           group='lost robot'),
    option('lost_robot_max_tries', 5, '... inflations per frame at most', group='lost robot'),
    option('lost_robot_max_sigma', [2.0, 1.0], 'm, rad: ... never beyond these σ of x/y and yaw',
           shape=2, group='lost robot'),
])


def _all_gated(decisions):
    return not any(d.accepted for d in decisions) and all(
        getattr(d, 'reason', GATED) == GATED for d in decisions)


class NeverLost(object):
    """``lost_robot_inflation: 0``: the decisions stand."""

    def retry(self, slam, ys, Rs, ss, decisions):
        """``(decisions, inflation (3, 3) added to P_rr, number of inflations)``."""
        return decisions, np.zeros((3, 3)), 0


class InflateRobot(object):
    """``lost_robot_inflation`` = α > 0 (see the module docstring)."""

    def __init__(self, params):
        self.alpha = float(params['lost_robot_inflation'])
        self.min_markers = int(params['lost_robot_min_markers'])
        self.max_tries = int(params['lost_robot_max_tries'])
        self.cap = np.asarray(params['lost_robot_max_sigma'], dtype=float)

    def retry(self, slam, ys, Rs, ss, decisions):
        """Inflate and update ``slam`` again with the frame ``(ys, Rs, ss)`` while every
        sighting is gated; returns the last decisions, the covariance added to the robot
        block (3, 3) and the number of inflations."""
        inflation = np.zeros((3, 3))
        if len(ys) < self.min_markers:
            return decisions, inflation, 0
        tries = 0
        for _ in range(self.max_tries):
            if not _all_gated(decisions):
                break
            P = slam.get_P()
            grow = (1.0 + self.alpha) ** 0.5
            if (math.sqrt(max(P[0, 0], P[1, 1])) * grow > self.cap[0]
                    or math.sqrt(P[2, 2]) * grow > self.cap[1]):
                break
            inflation = inflation + self.alpha * P[:3, :3]
            P[:3, :3] += self.alpha * P[:3, :3]
            slam.P = P
            tries += 1
            decisions = slam.update_batch(ys, Rs, ss)
        return decisions, inflation, tries


def lost_robot_policy(params):
    """The policy chosen by ``params['lost_robot_inflation']``."""
    return InflateRobot(params) if float(params['lost_robot_inflation']) > 0.0 else NeverLost()
