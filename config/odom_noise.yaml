# Parameters of odomNoise.py (node odomNoise), loaded privately by launch/odomNoise.launch.
sigma_v: 0.07          # m/s, std dev of the noise added to the forward speed (SPEC)
sigma_w: 0.06          # rad/s, std dev of the noise added to the yaw rate (SPEC)
seed: -1               # random seed; -1 = a fresh one at every start (logged)
max_dt: 0.1            # s, cap of one integration step (SPEC)
frame_id: odom_noise   # frame of /odomNoise
child_frame_id: base_link
reset_jump: 1.0        # s, a larger jump back in stamps restarts the integration
start_at_first_odom: true   # start the noisy pose at the first /odom pose (0 on a Kobuki)
odom_rate_min: 10.0    # Hz, /diagnostics warns when /odom arrives slower (0 = off)
max_clock_lead: 5.0    # s, a message stamped further ahead of the wall clock is refused (not with sim time)
max_stamp_delay: 2.0   # s, /diagnostics reports stamps further behind the clock (not refused)
latency_window: 500    # the last N messages of the latency statistics on /diagnostics (stamp to output)
# plausibility of /odom (the EKF has the same limits)
max_linear_speed: 1.4  # m/s, |v| above this is refused (Kobuki 0.7 m/s x 2)
max_angular_speed: 6.3 # rad/s, |w| above this is refused (Kobuki 3.14 rad/s x 2)
max_stamp_jump: 1.0    # s, a stamp further ahead of the newest accepted one is refused ...
future_confirmations: 2   # ... unless this many consecutive messages continue from it
