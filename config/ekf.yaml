# Parameters of turtlebotEKF.py (node ekf_slam), loaded privately by launch/ekf.launch.
# Every key here is also a default in code (ekf_node.NODE_DEFAULTS, ekf_pipeline.DEFAULTS).
map_frame: map
base_frame: base_link
odom_frame: odom_noise         # frame of the input odometry (child of map when publish_tf)
publish_tf: false              # map -> odom_frame (REP 105)
path_period: 0.2               # s between poses of ~path
path_max_length: 20000
filter_file: ''                # a student's filter classes (practice/); '' = the package's
map_file: ''                   # save/restore the landmark map here ('' = off; see ekf_node)
map_save_period: 10.0          # s between map saves (and one at shutdown)
load_map: true                 # start from map_file when it exists
smoother: false                # record the run so that ~smooth can re-estimate it all (ekf_node)
smoother_period: 0.0           # s between automatic smoothings (0 = on request only)
smoother_key_spacing: 1.0      # s, longest interval between two key poses of the smoother

# velocity filter, state [vx, vy, w]
velocity_P0: 0.05                        # initial variance
velocity_Q: [100.0, 100.0, 100.0]        # random walk of [vx, vy, w]; thesis 0.02 lags (ekf_pipeline)
velocity_R: [0.0049, 0.0001, 0.0036]     # twist variance: σv 0.07 m/s, σvy 0.01, σw 0.06 rad/s
# integrator, state [Δx, Δy, Δψ]
integrator_P0: 1.0e-8                    # thesis: 0.001 (see ekf_pipeline "Process noise")
integrator_noise: twist                  # twist | thesis
integrator_Q_scale: 1.0
# EKF-SLAM
initial_pose: [0.0, 0.0, 0.0]            # x (m), y (m), yaw (rad) in map
initial_pose_sigma: [0.001, 0.001, 0.001]
relocalization_sigma: [0.3, 0.3, 0.2]    # initial pose σ when starting on a saved map
gate_probability: 0.99                   # χ² gate, 2 dof (9.210)
first_estimate_jacobians: false          # FEJ-EKF: H at first estimates (filters/slam.py); off = textbook
measurement_sigma_floor: 0.02            # m; the thesis' correction leaves ~2 cm on the real camera
                                         # (SPEC); simulated worlds use config/ekf_sim.yaml's 0.005
measurement_sigma_scale: 1.0
min_sightings: 3                         # before a new landmark enters the map
init_agreement: 0.15                     # m, sightings must agree within this of their median
candidate_timeout: 2.0                   # s
# timing
max_dt: 0.1                              # s, cap of one odometry step
reset_jump: 1.0                          # s, a backwards jump larger than this resets
max_marker_age: 0.25                     # s, frames older than the newest odometry by more are dropped
max_queued_frames: 30                    # frames waiting for the odometry to reach their stamp
initial_pose_from_odom: true             # start (and restart) at the first odometry pose (ekf_pipeline)
