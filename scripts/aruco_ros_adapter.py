#!/usr/bin/env python3
"""Node aruco_ros_adapter (aruco_msgs/MarkerArray -> /ar_detector/ar_markers); see
ar_markers_correction.nodes.aruco_ros_adapter_node."""
from ar_markers_correction.nodes.aruco_ros_adapter_node import main

if __name__ == '__main__':
    main()
