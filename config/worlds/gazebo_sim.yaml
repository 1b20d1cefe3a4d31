# The simulated test environment of the thesis, its Gazebo copy of the CIRS arena (seed §9.5.2,
# Figure 9.12; SPEC "The two test environments"): six ArUco markers, no camera bias and no
# noise (as in the thesis' Gazebo).  Read by ar_markers_correction.sim.world.load_world().
#
# Frames and units: world frame `map` with the origin at the arena's south-west corner, x east,
# y north, z up; all lengths in metres, angles in degrees.  base_link is taken on the floor
# (z = 0).
#
# Markers: the thesis gives (x, y) in cm; here in m.  z = 0.25 m is the height of the marker
# centre (the 0.15 m tag models), 5 cm above the camera (mount z = 0.20 m).  facing_deg is the
# yaw of the printed face's normal, pointing into the arena: boundary-wall markers look along
# the wall's inward normal (south 90, east 180, west 0); 25 sits in the north-east corner
# (x = 2.89 is the east wall, like 24; y = 2.70 is the north wall) and looks diagonally into
# the arena (-135, south-west), so the lane driving north along the east side sees it.  The
# interior markers (on obstacles) face the lane that drives towards them: 23 faces north (seen
# from the x = 1.45 lane driving south), 20 faces east (seen from the y = 1.87 lane driving
# west and from the east end of the top lane).

name: gazebo_sim
description: >-
  Gazebo copy of the CIRS arena (simulated environment, ~2.9 x 2.7 m), no camera bias, no
  noise.
frame_id: map
arena: {x_min: 0.0, x_max: 2.89, y_min: 0.0, y_max: 2.70}

markers:
  - {id: 22, x: 0.15, y: 0.00, z: 0.25, facing_deg: 90.0, wall: south}
  - {id: 23, x: 1.23, y: 0.80, z: 0.25, facing_deg: 90.0, wall: interior}
  - {id: 24, x: 2.89, y: 0.90, z: 0.25, facing_deg: 180.0, wall: east}
  - {id: 20, x: 1.04, y: 1.87, z: 0.25, facing_deg: 0.0, wall: interior}
  - {id: 21, x: 0.00, y: 2.00, z: 0.25, facing_deg: 0.0, wall: west}
  - {id: 25, x: 2.89, y: 2.70, z: 0.25, facing_deg: -135.0, wall: north-east corner}

# Ids the corrector must accept for this world.  Markers 24 and 25 are outside the thesis'
# accepted list [16 .. 23] (SPEC notes it), so the thesis' corrector would drop them; a corrector
# configured for this world must accept this list, the thesis' ids plus 24 and 25.
accepted_ids: [16, 17, 18, 19, 20, 21, 22, 23, 24, 25]

# The closed route (the last waypoint joins back to the first).  The robot starts at rest on
# the first waypoint, yaw along the first segment (east), and drives one lap in two parts:
#   1. the perimeter, counter-clockwise: it drives at 24 (east), 25 (north), 21 and 20 (west),
#      22 (south);
#   2. the interior: east again (24), north (25), west towards 20, south towards 23, west,
#      south, and east back to the start (24).
# 14.7 m, ≈ 77 s at 0.2 m/s.  The driven path stays more than 0.25 m from the walls and more
# than 0.3 m from the markers (test/test_simulator.py checks it).
route:
  waypoints:
    - [1.60, 0.30]
    - [2.45, 0.30]
    - [2.45, 2.25]
    - [0.35, 2.25]
    - [0.35, 0.30]
    - [2.45, 0.30]
    - [2.45, 1.87]
    - [1.45, 1.87]
    - [1.45, 1.20]
    - [0.70, 1.20]
    - [0.70, 0.30]

# Differential-drive route follower (pure pursuit; see sim.route.follow_route).
robot:
  speed_mps: 0.2                  # cruise speed
  max_angular_rad_s: 0.5          # turn-rate limit
  max_accel_mps2: 0.3             # linear acceleration limit (also the final braking)
  max_angular_accel_rad_s2: 1.5   # angular acceleration limit
  lookahead_m: 0.3                # pure-pursuit lookahead along the route

# The simulated RealSense (same model and mount as the real robot).
camera:
  frame_id: camera_color_optical_frame
  # Pose of the camera body frame (x forward, y left, z up) in base_link; the optical frame
  # (x right, y down, z forward) is the body frame turned by the REP-103 optical rotation.
  mount: {x_m: 0.10, y_m: 0.0, z_m: 0.20, roll_deg: 0.0, pitch_deg: 0.0, yaw_deg: 0.0}
  fov_horizontal_deg: 62.0
  fov_vertical_deg: 42.5
  min_range_m: 0.15
  max_range_m: 4.5
  max_viewing_angle_deg: 60.0

# Gazebo's camera is perfect: no bias, no noise.  Set noise.enabled (or bias.enabled) to true,
# or pass noise=True to simulator.simulate(), to add the thesis' model to this world.
noise:
  enabled: false
  bias:
    enabled: false
    calibration_file: ../calibration_thesis.yaml   # used only when enabled
  sigma_x_poly2: [-0.0016, 0.00828, 0.0]
  sigma_z_poly2: [0.0009857, 0.006637, 0.0]
  sigma_y_m: 0.01
  sigma_floor_m: 0.001
  outlier_probability: 0.0
  outlier_sigma_m: 0.3
  false_detection_rate_per_frame: 0.0
  false_detection_ids: [30]

rates:
  odom_hz: 50
  detection_hz: 15

# What the corrector and the EKF use on this world's detections (run_offline --world; the
# bundled runs of make demo, ar_markers_correction.datasets.bundled): the calibration (bias
# surfaces and σ model) and the EKF overrides of a simulated camera. Paths relative to this file.
corrector:
  calibration_file: ../calibration_gazebo.yaml
  ekf_params: ../ekf_sim.yaml
