#!/usr/bin/env python3
"""Node ar_detector (OpenCV ArUco detector); see ar_markers_correction.nodes.detector_node."""
from ar_markers_correction.nodes.detector_node import main

if __name__ == '__main__':
    main()
