# Parameters of the OpenCV ArUco detector node (aruco_detector.py, node ar_detector);
# see ar_markers_correction.detector_node.
dictionary: DICT_ARUCO_ORIGINAL   # the thesis' dictionary (OpenCV id 16)
marker_size: 0.15                 # m, side of the black square (printed 900 px; +50 px white margin)
frame_id: ''                      # '' = the image's frame (camera_color_optical_frame)
corner_refinement: edges          # edges | none | subpix | contour | apriltag
min_marker_distance_rate: 0.01    # OpenCV's minMarkerDistanceRate (its default 0.05 loses thin-margin tags)
lazy: true                        # process images only while /ar_detector/* has subscribers
poll_period: 1.0                  # s, wall clock, between two subscriber-count checks
error_period: 5.0                 # s between two error messages of one kind
max_clock_lead: 5.0               # s, an image stamped further ahead of the wall clock is refused (not with sim time)
max_stamp_delay: 2.0              # s, /diagnostics reports stamps further behind the clock (not refused)
latency_window: 500               # the last N messages of the latency statistics on /diagnostics (stamp to output)
