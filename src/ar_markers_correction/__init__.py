"""ar_markers_correction: EKF-SLAM for a TurtleBot 2 with ArUco markers.

The modules of this package that do not end in ``_node`` are the ROS-free core
(numpy only; importable without rospy).  The ``*_node`` modules are the thin
ROS wrappers, the only ones importing rospy / tf2.
"""
