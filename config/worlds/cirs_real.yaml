# The real test environment of the thesis, built at CIRS (seed §9.5.1, Figure 9.11; SPEC "The two
# test environments"): a ≈ 2.8 × 2.8 m arena with tables and boxes as walls and obstacles, six
# ArUco markers.  Read by ar_markers_correction.sim.world.load_world().
#
# Frames and units: world frame `map` with the origin at the arena's south-west corner, x east,
# y north, z up; all lengths in metres, angles in degrees.  base_link is taken on the floor
# (z = 0).
#
# Markers: the thesis gives (x, y) in cm; here in m.  z is the height of the marker centre:
# 0.25 m, 5 cm above the camera (mount z = 0.20 m), so a marker ahead shows at optical
# y ≈ -0.05 m (y points down).  facing_deg is the yaw of the printed face's normal, pointing
# into the arena: a marker on a boundary wall looks along that wall's inward normal (south wall
# -> 90, east wall -> 180, north wall -> -90, west wall -> 0).  The two interior markers (on
# obstacles; the thesis does not give the obstacles' shape) face the route lane that drives
# towards them: 17 faces north (seen from the x = 1.55 lane driving south), 18 faces east (seen
# from the y = 1.87 lane driving west and from the east end of the top lane).
#
# Camera bias: this is the real environment, so the simulated RealSense carries the error the
# thesis measured: the inverse of its correction surfaces (config/calibration_thesis.yaml,
# polyX / polyZ, measured -> true), plus the thesis' Gaussian noise model.

name: cirs_real
description: >-
  CIRS arena of the thesis (real environment, ~2.8 x 2.8 m), with the RealSense bias the thesis
  measured and its noise model.
frame_id: map
arena: {x_min: 0.0, x_max: 2.8, y_min: 0.0, y_max: 2.8}

markers:
  - {id: 20, x: 0.13, y: 0.00, z: 0.25, facing_deg: 90.0, wall: south}
  - {id: 17, x: 1.23, y: 0.60, z: 0.25, facing_deg: 90.0, wall: interior}
  - {id: 19, x: 2.76, y: 0.76, z: 0.25, facing_deg: 180.0, wall: east}
  - {id: 18, x: 1.04, y: 1.87, z: 0.25, facing_deg: 0.0, wall: interior}
  - {id: 21, x: 0.00, y: 2.68, z: 0.25, facing_deg: 0.0, wall: west}
  - {id: 22, x: 2.45, y: 2.73, z: 0.25, facing_deg: -90.0, wall: north}

# Ids the corrector must accept for this world: the thesis' list [16 .. 23] (SPEC, corrector
# step 1), which covers every marker here.
accepted_ids: [16, 17, 18, 19, 20, 21, 22, 23]

# The closed route (the last waypoint joins back to the first).  The robot starts at rest on
# the first waypoint, yaw along the first segment (east), and drives one lap in two parts:
#   1. the perimeter, counter-clockwise: it drives head-on at 19 (east), 22 (north), 21 and 18
#      (west), 20 (south);
#   2. the interior: east again (19), north (22), west towards 18, south towards 17, west,
#      south, and east back to the start (19).
# 14.3 m, ≈ 75 s at 0.2 m/s.  The driven path stays more than 0.25 m from the walls and more
# than 0.3 m from the markers (test/test_simulator.py checks it).
route:
  waypoints:
    - [1.60, 0.30]
    - [2.35, 0.30]
    - [2.35, 2.25]
    - [0.35, 2.25]
    - [0.35, 0.30]
    - [2.35, 0.30]
    - [2.35, 1.87]
    - [1.55, 1.87]
    - [1.55, 1.05]
    - [0.70, 1.05]
    - [0.70, 0.30]

# Differential-drive route follower (pure pursuit; see sim.route.follow_route).
robot:
  speed_mps: 0.2                  # cruise speed
  max_angular_rad_s: 0.5          # turn-rate limit
  max_accel_mps2: 0.3             # linear acceleration limit (also the final braking)
  max_angular_accel_rad_s2: 1.5   # angular acceleration limit
  lookahead_m: 0.3                # pure-pursuit lookahead along the route

# RealSense D435i colour camera.
camera:
  frame_id: camera_color_optical_frame
  # Pose of the camera body frame (x forward, y left, z up) in base_link: 10 cm ahead of the
  # base centre, 20 cm above the floor, looking forward.  The optical frame (x right, y down,
  # z forward) is the body frame turned by the usual REP-103 optical rotation.
  mount: {x_m: 0.10, y_m: 0.0, z_m: 0.20, roll_deg: 0.0, pitch_deg: 0.0, yaw_deg: 0.0}
  fov_horizontal_deg: 62.0        # the usable field of view the thesis measured (§9.6.3)
  fov_vertical_deg: 42.5          # 2 atan(360 / 926.6) from K, 720 px high
  min_range_m: 0.15               # closer than this the marker does not fit in the image
  max_range_m: 4.5                # the corrector's limit too
  max_viewing_angle_deg: 60.0     # between the marker normal and the line to the camera

# Measurement error of the simulated detector, in the camera optical frame.
noise:
  enabled: true                   # Gaussian noise on the measured x, y, z
  bias:
    enabled: true                 # systematic error: inverse of the thesis' correction
    calibration_file: ../calibration_thesis.yaml   # relative to this file; its polyX, polyZ
  # Standard deviations (thesis Figures 9.23, 9.24; constants forced to 0), evaluated at the
  # TRUE |x|, |z|:  sigma = p0 v^2 + p1 v + p2, clamped below at sigma_floor_m.
  sigma_x_poly2: [-0.0016, 0.00828, 0.0]
  sigma_z_poly2: [0.0009857, 0.006637, 0.0]
  sigma_y_m: 0.01
  sigma_floor_m: 0.001
  # Optional gross errors, off by default.
  outlier_probability: 0.0        # per genuine detection: add N(0, outlier_sigma_m^2) to x, y, z
  outlier_sigma_m: 0.3
  false_detection_rate_per_frame: 0.0   # per frame: one detection of a marker that is not there
  false_detection_ids: [30]       # ids false detections take (30 is outside accepted_ids)

rates:
  odom_hz: 50                     # Kobuki /odom
  detection_hz: 15                # ArUco detector output

# What the corrector and the EKF use on this world's detections (run_offline --world; the
# bundled runs of make demo, ar_markers_correction.datasets.bundled): the calibration (bias
# surfaces and σ model) and the EKF overrides of a simulated camera. Paths relative to this file.
corrector:
  calibration_file: ../calibration_thesis.yaml
  ekf_params: ../ekf_sim.yaml
