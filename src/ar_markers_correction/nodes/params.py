"""The ROS parameters of every node, as options tables (ROS-free: no rospy, no messages).

Each node reads its table with ``ros_util.get_params(TABLE.defaults())``; ``tools/options_doc``
writes ``docs/parameters.md`` from these tables and ``test/test_options.py`` checks them
against ``config/*.yaml`` — both without importing a node. The EKF's filter options are
``core.pipeline.OPTIONS``, the noise injector's ``core.odom_noise.OPTIONS``.
"""
from ar_markers_correction.core.corrector import DEFAULT_ACCEPTED_IDS, DEFAULT_PLAUSIBLE_RANGE
from ar_markers_correction.core.options import OptionTable, option
from ar_markers_correction.vision.aruco_api import (CORNER_REFINEMENTS,
                                                    DEFAULT_ADAPTIVE_THRESH_WINDOWS,
                                                    DEFAULT_DICTIONARY,
                                                    DEFAULT_MARKER_SIZE,
                                                    DEFAULT_MIN_MARKER_DISTANCE_RATE,
                                                    DEFAULT_MIN_MARKER_PERIMETER_RATE)


def monitoring_options(rates=(), stamped='a message'):
    """The input-monitoring options of a node, then its ``latency_window``.

    Parameters
    ----------
    rates : sequence of (name, default, doc)
        The node's lowest input rates (Hz, 0 = off; group ``input monitoring``), first.
    stamped : str
        What the node receives, as ``max_clock_lead``'s doc names it ("a message").

    Returns
    -------
    list of Option
        ``rates``, ``max_clock_lead``, ``max_stamp_delay``, ``latency_window``.
    """
    own = [option(name, default, doc, group='input monitoring') for name, default, doc in rates]
    return own + [
        option('max_clock_lead', 5.0,
               's, %s stamped further ahead of the wall clock is refused (not with sim time)'
               % stamped, group='input monitoring'),
        option('max_stamp_delay', 2.0,
               's, /diagnostics reports stamps further behind the clock (not refused)',
               group='input monitoring'),
        option('latency_window', 500,
               'the last N messages of the latency statistics on /diagnostics (stamp to output)',
               group='latency'),
    ]


EKF_NODE = OptionTable('turtlebotEKF node', [
    option('map_frame', 'map', 'frame of the estimate (REP 105 map)', group='frames'),
    option('base_frame', 'base_link', 'robot frame; the corrected markers must be in it',
           group='frames'),
    option('odom_frame', 'odom_noise', 'frame of the input odometry, child of map with publish_tf',
           group='frames'),
    option('publish_tf', False, 'publish map → odom_frame (REP 105)', group='frames'),
    option('transform_tolerance', 0.1, 's, map → odom_frame is stamped this much after its pose '
           "(AMCL's transform_tolerance: tf consumers never extrapolate)", group='frames'),
    option('initialpose_topic', 'initialpose', "pose resets (rviz's 2D Pose Estimate publishes "
           '/initialpose)', group='frames'),
    option('pose_on_frame', False, 'publish ~pose again at once when a marker frame is applied '
           "to the newest odometry's state (the same stamp; not on tf or ~path); false: the "
           'correction goes out with the next odometry', group='outputs'),
    option('path_period', 0.2, 's between two poses of ~path', group='outputs'),
    option('path_max_length', 20000, 'poses kept in ~path', group='outputs'),
    option('filter_file', '', "a student's filter classes (practice/); '' = the package's",
           group='practice'),
    option('map_file', '', "save/restore the landmark map here ('' = off)", group='map file'),
    option('map_save_period', 10.0, 's between two map saves (and one at shutdown); mode slam only',
           group='map file'),
    option('load_map', True, 'start from map_file when it exists', group='map file'),
    option('smoother', False, 'record the run so that ~smooth can re-estimate it all',
           group='smoothing'),
    option('smoother_period', 0.0, 's between automatic smoothings (0 = on request only)',
           group='smoothing'),
    option('smoother_key_spacing', 1.0, 's, longest interval between two key poses of the smoother',
           group='smoothing'),
] + monitoring_options([('odom_rate_min', 10.0,
                         'Hz, /diagnostics warns when odom arrives slower (0 = off)'),
                        ('markers_rate_min', 0.0, 'Hz, ... when correctedPosition arrives '
                         'slower (0 = off: no marker in view is normal)')]))

#: The node's own options (frames); the injector's are ``core.odom_noise.OPTIONS``.
ODOM_NOISE_NODE = OptionTable('odomNoise node', [
    option('frame_id', 'odom_noise', 'frame of /odomNoise', group='frames'),
    option('child_frame_id', 'base_link', 'child frame of /odomNoise', group='frames'),
] + monitoring_options([('odom_rate_min', 10.0,
                         'Hz, /diagnostics warns when /odom arrives slower (0 = off)')]))

CORRECTOR = OptionTable('corrector', [
    option('accepted_ids', list(DEFAULT_ACCEPTED_IDS),
           "ArUco ids kept (the thesis' markersAcceptats)", group='corrector'),
    option('max_range', 4.5, 'm, largest accepted corrected z', group='corrector'),
    option('camera_frame', 'camera_aruco', "frame of the detections (the thesis' name)",
           group='corrector'),
    option('use_message_frame', False, "true: use each marker's header.frame_id instead",
           group='corrector'),
    option('target_frame', 'base_link', 'frame of /correctedPosition', group='corrector'),
    option('calibration_file', '', "calibration YAML; '' = the thesis' coefficients",
           group='corrector'),
    option('correction', True, 'false: bias surfaces off, deviation model kept '
           '(~correction_enabled: its deprecated name, read when ~correction is not set)',
           group='corrector'),
    option('tf_timeout', 0.2, 's to wait for camera_frame → target_frame at a message\'s stamp',
           group='corrector'),
    option('reset_jump', 1.0, 's, a larger jump back in stamps is a restart', group='corrector'),
    option('plausible_range', DEFAULT_PLAUSIBLE_RANGE,
           'm, a detection farther from the camera is implausible (refused, counted)',
           group='plausibility'),
    option('max_markers_per_frame', 100,
           'markers of one MarkerArray corrected at most; the rest are cut and counted',
           group='plausibility'),
] + monitoring_options([('markers_rate_min', 0.0,
                         'Hz, /diagnostics warns when the detections arrive slower (0 = off)')]))

DETECTOR = OptionTable('detector', [
    option('dictionary', DEFAULT_DICTIONARY, "ArUco dictionary (the thesis': OpenCV id 16)",
           group='detector'),
    option('marker_size', DEFAULT_MARKER_SIZE,
           'm, side of the black square (printed 900 px; +50 px white margin)', group='detector'),
    option('frame_id', '', "'' = the image's frame (camera_color_optical_frame)",
           group='detector'),
    option('corner_refinement', 'edges', 'corner refinement of cv2.aruco',
           choices=tuple(CORNER_REFINEMENTS), group='detector'),
    option('min_marker_distance_rate', DEFAULT_MIN_MARKER_DISTANCE_RATE,
           "OpenCV's minMarkerDistanceRate (its default 0.05 loses thin-margin tags)",
           group='detector'),
    option('adaptive_thresh_windows', list(DEFAULT_ADAPTIVE_THRESH_WINDOWS),
           "px, OpenCV's adaptiveThreshWinSize min, max, step (its 3, 23, 10 thresholds 3 "
           'times; one window runs as min, min + step on OpenCV 4.2)',
           shape=3, group='detector'),
    option('min_marker_perimeter_rate', DEFAULT_MIN_MARKER_PERIMETER_RATE,
           "OpenCV's minMarkerPerimeterRate (fraction of the image's larger side)",
           group='detector'),
    option('detection_width', 0, 'px, look for candidates in the image shrunk to this width '
           '(0 = full size); refined at full size', group='detector'),
    option('roi_tracking', False, "search only around the last image's markers between "
           'full-image searches', group='detector'),
    option('roi_margin', 1.0, 'ROI window beyond a marker, in marker sizes', group='detector'),
    option('full_frame_every', 10, 'with roi_tracking: a full-image search at least every N '
           'images (and whenever a marker is lost)', group='detector'),
    option('lazy', True, 'process images only while /ar_detector/* has subscribers',
           group='detector'),
    option('poll_period', 1.0, 's, wall clock, between two subscriber-count checks',
           group='detector'),
    option('error_period', 5.0, 's between two error messages of one kind', group='detector'),
] + monitoring_options(stamped='an image'))

#: simulator_node.py
SIMULATOR = OptionTable('simulator', [
    option('world', '', 'world YAML (config/worlds/*.yaml; required)', group='simulator'),
    option('seed', 0, 'seed of the detection noise (detections) or the image noise (images)',
           group='simulator'),
    option('mode', 'detections', 'what the camera publishes', choices=('detections', 'images'),
           group='simulator'),
    option('laps', 1, 'laps of the route; 0 = drive until duration', group='simulator'),
    option('duration', 0.0, 's of simulated time; 0 = until the laps are done', group='simulator'),
    option('rate_scale', 1.0, 'simulated seconds per wall second (> 1 needs /use_sim_time)',
           group='simulator'),
    option('publish_clock', None, 'publish /clock (default: /use_sim_time)', group='simulator'),
    option('start_delay', 1.0, 'wall s between the subscribers being there and the start',
           group='simulator'),
    option('wait_for_subscribers', True, 'start only when /odom and the camera have subscribers',
           group='simulator'),
    option('wait_timeout', 30.0, 'wall s to wait for them at most', group='simulator'),
    option('end_action', 'hold', 'after the run: park the robot or exit',
           choices=('hold', 'shutdown'), group='simulator'),
    option('image_rate', 10.0, 'Hz (images mode)', group='images'),
    option('image_scale', 0.5, 'image size / 1280x720 (K scaled with it)', group='images'),
    option('image_encoding', 'rgb8', "realsense2_camera's rgb8, bgr8 or mono8",
           choices=('rgb8', 'bgr8', 'mono8'), group='images'),
    option('image_noise', 2.0, 'Gaussian pixel noise, grey levels', group='images'),
    option('image_blur', 0.5, 'Gaussian blur, px', group='images'),
    option('odom_frame', 'odom', 'frame of /odom', group='frames'),
    option('base_frame', 'base_link', 'robot frame', group='frames'),
])

#: corrected_markers_viz.py
CORRECTED_VIZ = OptionTable('corrected markers display', [
    option('lifetime', 1.0, 's a detection stays drawn without a newer frame (0 = forever)',
           group='display'),
    option('diameter', 0.08, 'm, sphere diameter', group='display'),
    option('height', 0.3, "m, z the spheres are drawn at (negative: the measured z)",
           group='display'),
    option('text_height', 0.1, 'm, id label height', group='display'),
    option('label_offset', 0.12, 'm, the label beside the sphere (+y of its frame)',
           group='display'),
    option('color', [1.0, 0.85, 0.0, 1.0], 'sphere colour r, g, b, a (yellow)', shape=4,
           group='display'),
])

#: aruco_ros_adapter.py
ARUCO_ROS_ADAPTER = OptionTable('aruco_ros adapter', [
    option('frame_id', '', "frame of the published markers; '' = each marker's own",
           group='adapter'),
    option('marker_size', 0.15, 'm, the size written into the forwarded markers',
           group='adapter'),
])
