#!/usr/bin/env python3
"""Node turtlebotEKF (velocity EKF, integrator and EKF-SLAM); see
ar_markers_correction.nodes.ekf_node."""
from ar_markers_correction.nodes.ekf_node import main

if __name__ == '__main__':
    main()
