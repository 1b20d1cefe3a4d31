# Parameters of the OpenCV ArUco detector node (aruco_detector.py, node ar_detector);
# see ar_markers_correction.detector_node.
dictionary: DICT_ARUCO_ORIGINAL   # the thesis' dictionary (OpenCV id 16)
marker_size: 0.15                 # m, side of the black square (printed 900 px; +50 px white margin)
frame_id: ''                      # '' = the image's frame (camera_color_optical_frame)
corner_refinement: edges          # edges | none | subpix | contour | apriltag
min_marker_distance_rate: 0.01    # OpenCV's minMarkerDistanceRate (its default 0.05 loses thin-margin tags)
adaptive_thresh_windows: [13, 13, 10]  # px, OpenCV's adaptiveThreshWinSize min, max, step (one threshold; bench/detector)
min_marker_perimeter_rate: 0.03   # OpenCV's minMarkerPerimeterRate (fraction of the image's larger side)
detection_width: 0                # px, look for candidates in the image shrunk to this width (0 = full size)
roi_tracking: false               # search only around the last image's markers between full-image searches
roi_margin: 1.0                   # ROI window beyond a marker, in marker sizes
full_frame_every: 10              # with roi_tracking: a full-image search at least every N images
lazy: true                        # process images only while /ar_detector/* has subscribers
poll_period: 1.0                  # s, wall clock, between two subscriber-count checks
error_period: 5.0                 # s between two error messages of one kind
max_clock_lead: 5.0               # s, an image stamped further ahead of the wall clock is refused (not with sim time)
max_stamp_delay: 2.0              # s, /diagnostics reports stamps further behind the clock (not refused)
latency_window: 500               # the last N messages of the latency statistics on /diagnostics (stamp to output)
