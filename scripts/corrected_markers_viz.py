#!/usr/bin/env python3
"""Node corrected_markers_viz (/correctedPosition as rviz markers); see
ar_markers_correction.nodes.corrected_viz_node."""
from ar_markers_correction.nodes.corrected_viz_node import main

if __name__ == '__main__':
    main()
