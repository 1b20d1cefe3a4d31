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
# exactly); the deviation model DERIVED FROM THE DATA by scripts/estimate_noise on all five
# robots of Dataset 7 (16,029 sightings against the Vicon pose and the surveyed landmarks;
# calibration/sighting_fit.py), reproducible with (README, "Noise from data"):
#   scripts/estimate_noise r1.bag r2.bag r3.bag r4.bag r5.bag --config config/mrclam.yaml --out o.yaml
# (the fit does not depend on the deviation / twist sigmas it replaces: a fixed point):
#   along the line of sight (polyZ_dev, of |z'|): robust shape [-0.00478, 0.05237, 0.0115]
#     (0.06 m at 1 m, 0.13 m at 3 m), ML scale s2 1.71 (heavier tails than a Gaussian), the
#     errors of one landmark correlated over ~50 s of its sightings: information inflation
#     kappa 21.0 -> sigma = shape x sqrt(1.71 x 21.0) = shape x 6.00;
#   across it (polyX_dev, of |x'|): shape [0.00109, 0.00115, 0.02859], s2 1.86, kappa 27.3
#     -> x 7.12.
# The EKF reads polyZ_dev as the sigma ALONG the ray and polyX_dev ACROSS it
# (ekf measurement_cov_frame: ray). A white-noise filter fed correlated sightings at their
# one-sighting sigma is overconfident (the errors of a landmark do not average out); at
# sqrt(kappa) x that sigma a track of sightings carries the information it really has. (Until
# 2026-12-15 this file held the robust fit x4 along, x2 across, chosen by an ATE sweep.)
# run_offline --config config/mrclam.yaml reads this file too: no odomNoise.
noise: false

calibration:
  description: MRCLAM Dataset 7 barcode camera (range/bearing), no bias; polyX_dev / polyZ_dev
    (sigma across / along the ray) estimated by estimate_noise (config/mrclam.yaml explains).
  polyX: [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  polyZ: [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  polyX_dev: [0.007783507547503033, 0.008218915113069615, 0.2036403804092061]
  polyZ_dev: [-0.028641527463196904, 0.31404915471152034, 0.06896605752051273]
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
  # Odometry noise DERIVED FROM THE DATA (scripts/estimate_noise, the same run as the
  # calibration above; calibration/noise_fit.py): sigma = linear x [|v|, |v|, |w|] + constant,
  # white noise averaged over 1 s. The maximum likelihood over 4430 windows of 1 s
  # (linear [0.1465, 0, 0.1668], constant [0.0026, 0.0023, 0.0087]: increment NEES 2.41,
  # ideal 3), times sqrt(kappa) of the windows' correlation (x 7.0, sideways 60.2, heading 3.1:
  # a speed error persists over a straight stretch), so that a stretch of windows has its
  # true variance. (Until 2026-12-15: the dataset README's 0.5 |v| + 0.01, 0.05 |w| + 0.04.)
  integrator_noise: velocity
  twist_sigma_linear: [0.3885865347404495, 0.0, 0.2935950512884809]
  twist_sigma_constant: [0.006844174608584259, 0.018055116964961204, 0.015241457829492993]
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
