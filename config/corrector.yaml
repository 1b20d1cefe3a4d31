# Parameters of dataGetter.py (node ar_marker_corrector), loaded privately by launch/dataGetter.launch.
accepted_ids: [16, 17, 18, 19, 20, 21, 22, 23]   # the thesis' markersAcceptats
max_range: 4.5               # m, largest accepted corrected z
camera_frame: camera_aruco   # frame of the detections (the thesis' name)
use_message_frame: false     # true: use each marker's header.frame_id instead
target_frame: base_link
calibration_file: ''         # '' = the thesis' coefficients; launch passes config/calibration_thesis.yaml
correction: true             # false: bias surfaces off, deviation model kept (old name correction_enabled)
tf_timeout: 0.2              # s to wait for camera_frame -> target_frame at a message's stamp
reset_jump: 1.0              # s, a larger jump back in stamps is a restart
plausible_range: 20.0        # m, a detection farther from the camera is implausible (refused, counted)
max_markers_per_frame: 100   # markers of one MarkerArray corrected at most; the rest are cut and counted
markers_rate_min: 0.0        # Hz, /diagnostics warns when the detections arrive slower (0 = off)
max_clock_lead: 5.0          # s, a message stamped further ahead of the wall clock is refused (not with sim time)
max_stamp_delay: 2.0         # s, /diagnostics reports stamps further behind the clock (not refused)
latency_window: 500          # the last N messages of the latency statistics on /diagnostics (stamp to output)
