# Parameters of turtlebotEKF.py (node turtlebotEKF), loaded privately by launch/turtlebotEKF.launch.
# Every key is an option of nodes/ekf_node.py NODE_OPTIONS or core/pipeline.py OPTIONS with its
# default (test/test_options.py checks both ways); docs/parameters.md explains each one.
# -- turtlebotEKF node
map_frame: map                            # frame of the estimate (REP 105 map)
base_frame: base_link                     # robot frame; the corrected markers must be in it
odom_frame: odom_noise                    # frame of the input odometry, child of map with publish_tf
publish_tf: false                         # publish map → odom_frame (REP 105)
transform_tolerance: 0.1                  # s, map → odom_frame is stamped this much after its pose (AMCL's transform_tolerance: tf consumers never extrapolate)
initialpose_topic: initialpose            # pose resets (rviz's 2D Pose Estimate publishes /initialpose)
pose_on_frame: false                      # publish ~pose again at once when a marker frame is applied to the newest odometry's state (the same stamp; not on tf or ~path); false: the correction goes out with the next odometry
path_period: 0.2                          # s between two poses of ~path
path_max_length: 20000                    # poses kept in ~path
filter_file: ''                           # a student's filter classes (practice/); '' = the package's
map_file: ''                              # save/restore the landmark map here ('' = off)
map_save_period: 10.0                     # s between two map saves (and one at shutdown); mode slam only
load_map: true                            # start from map_file when it exists
smoother: false                           # record the run so that ~smooth can re-estimate it all
smoother_period: 0.0                      # s between automatic smoothings (0 = on request only)
smoother_key_spacing: 1.0                 # s, longest interval between two key poses of the smoother
odom_rate_min: 10.0                       # Hz, /diagnostics warns when odom arrives slower (0 = off)
markers_rate_min: 0.0                     # Hz, ... when correctedPosition arrives slower (0 = off)
max_clock_lead: 5.0                       # s, a message stamped further ahead of the wall clock is refused (not with sim time)
max_stamp_delay: 2.0                      # s, /diagnostics reports stamps further behind the clock (not refused)
latency_window: 500                       # the last N messages of the latency statistics on /diagnostics (stamp to output)
# -- EKF-SLAM
initial_pose: [0.0, 0.0, 0.0]             # x (m), y (m), yaw (rad) of the start in the map frame
initial_pose_sigma: [0.001, 0.001, 0.001] # std devs of the initial pose
initial_pose_from_odom: true              # start (and restart) at the first odometry pose
relocalization_sigma: [0.3, 0.3, 0.2]     # initial pose σ (m, m, rad) when starting on a saved map
gate_probability: 0.99                    # χ² gate of a sighting, 2 dof
refilter_late_frames: true                # a frame older than one already applied is applied at its own stamp by re-filtering from the saved state (off: dropped as markers_stale)
slam_filter: textbook                     # textbook: the EKF-SLAM of filters/slam.py; fej: its First-Estimates Jacobians; invariant: the right-invariant EKF of filters/invariant_slam.py (textbook, fej, invariant)
frame_update: sequential                  # sequential: a frame's sightings applied one after the other, each linearised and gated at the state the previous one left; joint: all gated at the state before the frame and applied in one stacked update (filters/joint_update.py: about 4x cheaper with 50 landmarks in view; slam_filter textbook or fej) (sequential, joint)
first_estimate_jacobians: false           # old name of slam_filter: fej (true selects fej whatever slam_filter says) (experimental)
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
max_marker_age: 2.0                       # s, marker frames older than the newest odometry by more are dropped; younger late ones are applied at their own stamp
max_queued_frames: 300                    # frames waiting for the odometry to reach their stamp (10 s at 30 Hz)
# -- lost robot
lost_robot_inflation: 0.0                 # α: P_rr += α·P_rr when a whole frame is gated (0 = off)
lost_robot_min_markers: 2                 # ... for a frame of at least this many known landmarks
lost_robot_max_tries: 5                   # ... inflations per frame at most
lost_robot_max_sigma: [2.0, 1.0]          # m, rad: ... never beyond these σ of x/y and yaw
# -- plausibility
max_linear_speed: 1.4                     # m/s, |vx| or |vy| above this is refused (Kobuki 0.7 m/s x 2)
max_angular_speed: 6.3                    # rad/s, |w| above this is refused (Kobuki 3.14 rad/s x 2)
max_stamp_jump: 1.0                       # s, a stamp further ahead of the newest accepted one is refused ...
future_confirmations: 2                   # ... unless this many consecutive messages continue from it (a real gap)
max_frame_lead: 10.0                      # s, a marker frame further ahead of the newest odometry is refused (an EKF that fell behind its odometry queue sees frames ahead by that backlog)
max_marker_range: 20.0                    # m, a sighting farther from base_link is refused
max_marker_sigma: 5.0                     # m, a sighting whose σ exceeds this is refused
max_markers_per_frame: 100                # markers of one frame used at most; the rest are cut and counted
# -- localization
mode: slam                                # slam: build the map and localize on it; localization: on the saved map (map_file), robot pose only, the map fixed with its uncertainty
localization_start: map_fix               # map_fix: no pose until two known landmarks give one; initial_pose: start at initial_pose (σ initial_pose_sigma), tentative until the map confirms it
localization_add_landmarks: false         # unmapped ids enter the map (as fixed landmarks) instead of being ignored
relocalize_after_frames: 3                # frames in a row with known landmarks outside the gate before relocalizing
relocalization_window: 10.0               # s of frames a map fix may use (two landmarks seen one at a time, with the odometry between)
relocalization_window_frames: 60          # frames a map fix may use at most
relocalization_max_sigma: [0.3, 0.2]      # m, rad: a map fix less certain than this waits for more sightings
relocalization_max_pairs: 40              # sightings a map fix uses at most (the newest)
