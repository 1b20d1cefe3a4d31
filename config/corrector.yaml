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
