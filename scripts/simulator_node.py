#!/usr/bin/env python3
"""Node simulator (live TurtleBot + camera simulator); see ar_markers_correction.nodes.sim_node."""
from ar_markers_correction.nodes.sim_node import main

if __name__ == '__main__':
    main()
