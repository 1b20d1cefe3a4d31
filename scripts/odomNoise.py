#!/usr/bin/env python3
"""Node odomNoise (the odometry noise injector); see ar_markers_correction.nodes.odom_noise_node."""
from ar_markers_correction.nodes.odom_noise_node import main

if __name__ == '__main__':
    main()
