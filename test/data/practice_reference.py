"""The reference solution of the practice, for the grader's tests: the package's own filter
classes, re-exported under the practice's names (a student's file has the same shape)."""
from ar_markers_correction.filters import (  # noqa: F401
    ExtendedKalmanFilter, TurtlebotEkfSlam, TurtlebotVelocityEkf, VelocityIntegrator)
