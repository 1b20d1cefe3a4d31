# The UTIAS MRCLAM robots (iRobot Create + monocular barcode camera) through our pipeline:
# the sensor model of their camera and the EKF overrides, for bags written by
# scripts/mrclam_to_bag (ar_markers_correction.datasets.mrclam). Read by mrclam.load_config /
# mrclam.runner_args and bench/mrclam; no odomNoise node (noise=False): the commands ARE the
# noisy odometry. Sections: calibration (a CalibrationModel, calibration_model.py), accepted_ids and
# max_range (the corrector's), mount (corrector.launch's cam_* args), ekf (core.pipeline
# OPTIONS overrides, docs/parameters.md). For a live replay, pass the sections to corrector.launch:
#   noise:=false accepted_ids:="[6, ..., 20]" cam_x:=0 cam_y:=0 cam_z:=0 (the default
#   cam_yaw/cam_roll -pi/2 are the optical rotation), calibration_file / ekf_params: the
#   calibration and ekf sections each as a flat YAML file.

# Camera model: no bias surface (identity; the sightings come as range/bearing, converted
# exactly), and the deviation model fitted to the data themselves (all five robots of
# Dataset 7, 16067 sightings, each against the Vicon pose interpolated at its stamp:
# `mrclam_to_bag --fit-sensor-model`, mrclam_sensor.fit_sensor_model): fit_poly2 on the
# robust std (1.4826 MAD) per bin of
#   across the line of sight, r * (bearing error), binned by |x'| (0.25 m bins):
#     fit [0.0012488, -0.0009456, 0.0298963] -- flat, 0.029-0.037 m (~0.01 rad at 3 m);
#   along it, the range error, binned by |z'| (0.5 m bins):
#     fit [-0.0032830, 0.0380033, 0.0421916] -- 0.09 m at 1.3 m to 0.21 m at 5.7 m.
# The EKF reads polyZ_dev as the sigma ALONG the ray and polyX_dev ACROSS it
# (ekf measurement_cov_frame: ray). Both are inflated: x 2 across, x 4 along. The errors of one
# landmark are correlated over its consecutive sightings (the range error's median moves by
# +-0.1-0.2 m between landmarks and ranges, README: per-landmark offsets of 0.3-0.4 m on robot
# 4), so independent Gaussian sightings at the robust std make every estimator overconfident;
# the factors were chosen by a sweep of along x2-x6 and across x1-x3 on all five robots (EKF
# aligned ATE, mean over robots 0.209 at x2/x1, 0.166 at x4/x2, flat beyond); the batch
# smoother of bench/mrclam improves from the same inflation.
# run_offline --config config/mrclam.yaml reads this file too: no odomNoise.
noise: false

calibration:
  description: MRCLAM Dataset 7 barcode camera (range/bearing), no bias; sigma along the line of
    sight (polyZ_dev, of |z'|) = 4 x the robust fit, across it (polyX_dev, of |x'|) = 2 x the
    robust fit (config/mrclam.yaml explains).
  polyX: [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  polyZ: [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  polyX_dev: [0.0024977, -0.0018911, 0.0597925]
  polyZ_dev: [-0.0131319, 0.1520131, 0.1687663]
  sigma_y: 0.01
  sigma_floor: 0.001

# The landmark SUBJECT numbers (the converter's marker ids); the robots (1-5) are dropped by the
# converter already.
accepted_ids: [6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]
# m, gate on the optical z = r cos(bearing); the data's longest range is 8.42 m (robot 5).
max_range: 8.5

# base_link -> camera_aruco: the camera at the robot's origin, looking along x (optical frame).
mount: {cam_x: 0.0, cam_y: 0.0, cam_z: 0.0, cam_yaw: -1.5707963267948966, cam_pitch: 0.0,
        cam_roll: -1.5707963267948966}

ekf:
  # The commands hold until the next one, and the logged commands come in bursts with gaps of
  # up to 1.4 s (the robot keeps executing the last command): integrate every gap whole.
  odom_twist_hold: next
  max_dt: 1.5
  # Measured against Vicon on all five robots (heading and distance increments over 1-2 s
  # windows, commands held): the robot executes a command 0.20-0.25 s after its stamp and
  # drives 0.87-0.91 x the commanded speed, turns 0.94-0.96 x the commanded rate.
  odom_delay: 0.22
  odom_twist_scale: [0.9, 1.0, 0.95]
  max_marker_age: 0.5          # s: the frames now wait up to odom_delay for their odometry
  # The commands are not noisy in themselves: the velocity filter passes them through.
  velocity_R: [1.0e-6, 1.0e-6, 1.0e-6]
  # Odometry noise (README): sigma_v = 0.5 |v| + 0.01 m/s, sigma_w = 0.05 |w| + 0.04 rad/s as
  # white noise averaged over 1 s; sideways 0.01 m/s (the Create cannot move sideways: slip).
  # Conservative on the distance (increment NEES ~0.1-0.3 along x) and about right on the
  # heading (heavy-tailed: bursts at command changes).
  integrator_noise: velocity
  twist_sigma_linear: [0.5, 0.0, 0.05]
  twist_sigma_constant: [0.01, 0.01, 0.04]
  twist_noise_averaging: 1.0
  # Range along the line of sight, bearing across it (see calibration above).
  measurement_cov_frame: ray
  # After a long stretch without landmarks (robot 3: 19 s of turning on the spot, 0.5 rad of
  # heading error) every sighting fails the 99 % gate and the filter never recovers (aligned
  # ATE 0.9-1.1 m on robots 3 and 5): inflate the robot's covariance and retry the frame.
  lost_robot_inflation: 1.0
  # The barcode camera sees a landmark now and then, not in every frame, and two landmarks
  # stand 0.18 m apart: no sighting-rate condition, no exclusion around mapped landmarks.
  init_min_fraction: 0.0
  init_exclusion: 0.0
