"""ROS-free numpy core of the EKF-SLAM (thesis section 8.5).

Class hierarchy (the thesis' names)::

    ExtendedKalmanFilter            generic EKF: prediction / update / gating
    +-- TurtlebotVelocityEkf        [vx, vy, w], constant velocity
    +-- VelocityIntegrator          [dx, dy, dpsi] increments between updates
    +-- TurtlebotEkfSlam            [x, y, psi, l1x, l1y, ...]
        +-- InvariantEkfSlam        the same state, right-invariant EKF (SE_{1+k}(2))
"""
from .angles import wrap_angle
from .ekf import ExtendedKalmanFilter
from .gating import GateDecision, chi2_cdf, chi2_threshold
from .integrator import VelocityIntegrator
from .invariant_slam import InvariantEkfSlam
from .slam import TurtlebotEkfSlam, apply_symmetric_lowrank
from .velocity_ekf import TurtlebotVelocityEkf

__all__ = [
    'ExtendedKalmanFilter',
    'GateDecision',
    'InvariantEkfSlam',
    'TurtlebotEkfSlam',
    'TurtlebotVelocityEkf',
    'VelocityIntegrator',
    'apply_symmetric_lowrank',
    'chi2_cdf',
    'chi2_threshold',
    'wrap_angle',
]
