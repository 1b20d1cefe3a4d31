# Parameters of odomNoise.py (node odomNoise), loaded privately by launch/odomNoise.launch.
sigma_v: 0.07          # m/s, std dev of the noise added to the forward speed (SPEC)
sigma_w: 0.06          # rad/s, std dev of the noise added to the yaw rate (SPEC)
seed: -1               # random seed; -1 = a fresh one at every start (logged)
max_dt: 0.1            # s, cap of one integration step (SPEC)
frame_id: odom_noise   # frame of /odomNoise
child_frame_id: base_link
reset_jump: 1.0        # s, a larger jump back in stamps restarts the integration
start_at_first_odom: true   # start the noisy pose at the first /odom pose (0 on a Kobuki)
