#!/usr/bin/env python3
"""Node ar_marker_corrector (the marker corrector); see
ar_markers_correction.nodes.corrector_node."""
from ar_markers_correction.nodes.corrector_node import main

if __name__ == '__main__':
    main()
