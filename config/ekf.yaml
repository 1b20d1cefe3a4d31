# Parameters of turtlebotEKF.py (node turtlebotEKF), loaded privately by launch/turtlebotEKF.launch.
# Every key is an option of nodes/ekf_node.py NODE_OPTIONS or core/pipeline.py OPTIONS with its
# default (test/test_options.py checks both ways); docs/parameters.md explains each one.
# -- turtlebotEKF node
map_frame: map                            # frame of the estimate (REP 105 map)
base_frame: base_link                     # robot frame; the corrected markers must be in it
odom_frame: odom_noise                    # frame of the input odometry, child of map with publish_tf
publish_tf: false                         # publish map → odom_frame (REP 105)
path_period: 0.2                          # s between two poses of ~path
path_max_length: 20000                    # poses kept in ~path
filter_file: ''                           # a student's filter classes (practice/); '' = the package's
map_file: ''                              # save/restore the landmark map here ('' = off)
map_save_period: 10.0                     # s between two map saves (and one at shutdown)
load_map: true                            # start from map_file when it exists
smoother: false                           # record the run so that ~smooth can re-estimate it all
smoother_period: 0.0                      # s between automatic smoothings (0 = on request only)
smoother_key_spacing: 1.0                 # s, longest interval between two key poses of the smoother
# -- EKF-SLAM
initial_pose: [0.0, 0.0, 0.0]             # x (m), y (m), yaw (rad) of the start in the map frame
initial_pose_sigma: [0.001, 0.001, 0.001] # std devs of the initial pose
initial_pose_from_odom: true              # start (and restart) at the first odometry pose
relocalization_sigma: [0.3, 0.3, 0.2]     # initial pose σ (m, m, rad) when starting on a saved map
gate_probability: 0.99                    # χ² gate of a sighting, 2 dof
first_estimate_jacobians: false           # FEJ-EKF: H at the first estimates (filters/slam.py); off = textbook (experimental)
# -- velocity filter
velocity_P0: 0.05                         # initial variance of the velocity filter, (m/s)² and (rad/s)²
velocity_Q: [100.0, 100.0, 100.0]         # random-walk intensity of [vx, vy, w] (thesis: 0.02, which lags ~0.5 s)
velocity_R: [0.0049, 0.0001, 0.0036]      # twist variance [vx, vy, w]: σv 0.07 m/s, σvy 0.01 m/s (slip), σw 0.06 rad/s
# -- integrator
integrator_P0: 1.0e-08                    # initial variance of each increment window (thesis: 0.001)
integrator_noise: twist                   # a piece's process noise: the measured twist's, the thesis' or speed-proportional
integrator_Q_scale: 1.0                   # multiplies the integrator's Q
max_dt: 0.1                               # s, cap of one odometry step (SPEC)
# -- motion model
odom_twist_hold: previous                 # a twist holds over the interval ending at its stamp (previous) or until the next (next)
odom_delay: 0.0                           # s, a twist stamped t acts at t + odom_delay (commands)
odom_twist_scale: [1.0, 1.0, 1.0]         # multiplies [vx, vy, w] of every message
twist_sigma_linear: [0.0, 0.0, 0.0]       # integrator_noise velocity: σ per unit of [|vx|, |vx|, |w|]
twist_sigma_constant: [0.07, 0.01, 0.06]  # integrator_noise velocity: constant σ of [vx, vy, w] (m/s, m/s, rad/s)
twist_noise_averaging: 1.0                # s, τ: the twist σ is the std of its error averaged over τ
# -- measurement model
measurement_sigma_floor: 0.02             # m, lower bound of a marker's σx, σy (simulated worlds: 0.005)
measurement_sigma_scale: 1.0              # multiplies the corrector's σ (model mismatch margin)
measurement_cov_frame: base               # the corrector's σx, σy along base_link's axes, or along / across the line of sight
# -- landmark initialisation
min_sightings: 3                          # sightings before a new landmark enters the map
init_agreement: 0.15                      # m, those sightings must lie this close to their median
candidate_timeout: 2.0                    # s, a candidate not seen for this long is forgotten
init_window: 7                            # frames over which a candidate's sighting rate is judged
init_min_fraction: 0.85                   # seen in this fraction of the last init_window frames (0 = any rate)
init_exclusion: 0.25                      # m, a candidate sighting this close to a mapped landmark is a misread
# -- timing
reset_jump: 1.0                           # s, odometry jumping backwards by more than this resets the filter
max_marker_age: 0.25                      # s, marker frames older than the newest odometry by more are dropped
max_queued_frames: 30                     # frames waiting for the odometry to reach their stamp (~2 s at 15 Hz)
# -- lost robot
lost_robot_inflation: 0.0                 # α: P_rr += α·P_rr when a whole frame is gated (0 = off)
lost_robot_min_markers: 2                 # ... for a frame of at least this many known landmarks
lost_robot_max_tries: 5                   # ... inflations per frame at most
lost_robot_max_sigma: [2.0, 1.0]          # m, rad: ... never beyond these σ of x/y and yaw
