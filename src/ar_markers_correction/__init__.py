"""ar_markers_correction: EKF-SLAM for a TurtleBot 2 with ArUco markers.

The modules of this package that do not end in ``_node`` are the ROS-free core
(numpy only; importable without rospy).  The ``*_node`` modules are the thin
ROS wrappers, the only ones importing rospy / tf2.
"""

# When this source tree comes first on sys.path (unit tests with PYTHONPATH=src), the
# generated messages (ar_markers_correction.msg) are in catkin's devel space: span both, as
# catkin's own devel __init__ does.
from pkgutil import extend_path as _extend_path

__path__ = _extend_path(__path__, __name__)
del _extend_path
