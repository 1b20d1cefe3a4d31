<launch>
  <!-- The whole system of the thesis: detector, camera mount, corrector, odometry noise,
       EKF-SLAM and rviz. Replay a run with: rosbag play -(-)clock run.bag, and use_sim_time:=true -->
  <arg name="use_sim_time" default="false"/>
  <arg name="detector" default="none"
       doc="none (detections come from a bag or the simulator) | opencv (our cv2.aruco node) | aruco_ros"/>
  <arg name="marker_size" default="0.15" doc="detector: side of the black marker square, m (Gazebo tags: 0.135)"/>
  <arg name="dictionary" default="DICT_ARUCO_ORIGINAL" doc="detector:=opencv: OpenCV DICT_* name"/>
  <arg name="image" default="/camera/color/image_raw" doc="detector: sensor_msgs/Image topic"/>
  <arg name="camera_info" default="/camera/color/camera_info" doc="detector: sensor_msgs/CameraInfo topic"/>
  <arg name="camera_frame" default="camera_color_optical_frame"
       doc="detector:=aruco_ros: the optical frame of the image (marker_publisher's camera_frame)"/>
  <arg name="noise" default="true" doc="false: no odomNoise node, the EKF reads /odom"/>
  <arg name="odom_topic" default="$(eval '/odomNoise' if arg('noise') else '/odom')" doc="the EKF's odometry"/>
  <arg name="odom_frame" default="$(eval 'odom_noise' if arg('noise') else 'odom')" doc="frame of odom_topic"/>
  <arg name="seed" default="-1" doc="deprecated alias of noise_seed"/>
  <arg name="noise_seed" default="$(arg seed)" doc="seed of the odometry noise (odomNoise); -1 = fresh"/>
  <arg name="correction" default="true" doc="false: the corrector's bias surfaces off"/>
  <arg name="accepted_ids" default="[16, 17, 18, 19, 20, 21, 22, 23]" doc="ArUco ids the corrector keeps"/>
  <arg name="calibration_file" default="$(find ar_markers_correction)/config/calibration_thesis.yaml"/>
  <arg name="rviz" default="$(eval optenv('DISPLAY', '') != '')" doc="default: on when a display exists"/>
  <arg name="publish_tf" default="false" doc="EKF publishes map -> odom frame (REP 105)"/>
  <arg name="transform_tolerance" default="0.1" doc="s, map -> odom is future-dated by this (as AMCL's)"/>
  <arg name="base_frame" default="base_link"
       doc="robot frame of the corrected markers and of the EKF's pose (base_footprint on the Kobuki: launch/robot.launch)"/>
  <arg name="mode" default="slam" doc="slam | localization (on map_file, robot pose only)"/>
  <arg name="frame_update" default="" doc="sequential | joint (one stacked update per frame: many markers in view); '' = config/ekf.yaml's"/>
  <arg name="pose_on_frame" default="" doc="true: ~pose again at once when a marker frame is applied (same stamp, not on tf); '' = config/ekf.yaml's"/>
  <arg name="display_frames" default="true"
       doc="static identity map -> odom and map -> odom_noise, so that the truth (/odom) and the noisy
            odometry (/odomNoise) are drawn next to the estimate, as in the thesis' figures"/>
  <arg name="filter_file" default="" doc="run a student's filter classes instead of the package's"/>
  <arg name="ekf_params" default="" doc="EKF parameter overrides (YAML), e.g. config/ekf_sim.yaml"/>
  <arg name="map_file" default="" doc="save / restore the EKF's landmark map (YAML); '' = off"/>
  <arg name="smoother" default="false" doc="record the run: rosservice call /turtlebotEKF/smooth re-estimates it with all the data"/>
  <arg name="smoother_period" default="0.0" doc="s between automatic smoothings (0 = on request only)"/>
  <!-- camera mount base_link -> camera_aruco (camera optical frame: x right, y down, z forward) -->
  <arg name="camera_mount" default="true" doc="false when tf already has base_link -> camera_aruco"/>
  <arg name="cam_parent" default="base_link" doc="frame the camera is mounted on (camera_mount and realsense)"/>
  <arg name="cam_x" default="0.10"/> <arg name="cam_y" default="0.0"/> <arg name="cam_z" default="0.20"/>
  <arg name="cam_yaw" default="-1.5707963267948966"/> <arg name="cam_pitch" default="0.0"/>
  <arg name="cam_roll" default="-1.5707963267948966"/>
  <!-- RealSense D435i (docs/realsense.md). realsense:=true starts realsense2_camera (colour
       1280x720 at 30 fps, the resolution of the thesis' intrinsics; no depth) and replaces the
       camera_mount above by the chain base_link -> camera_link (ours, rs_*: the camera body on
       the robot, x forward, z up) -> camera_color_frame -> camera_color_optical_frame (the
       driver's, from the device's factory extrinsics), with camera_aruco an alias (identity) of
       camera_color_optical_frame. aruco_from_driver:=false publishes camera_link -> camera_aruco
       from the aruco_* args instead (default: the colour optical frame's nominal pose). -->
  <arg name="realsense" default="false" doc="start the RealSense driver (realsense2_camera)"/>
  <arg name="rs_serial_no" default="" doc="serial number of the camera ('': the first one found)"/>
  <arg name="rs_x" default="0.10"/> <arg name="rs_y" default="0.0"/> <arg name="rs_z" default="0.20"/>
  <arg name="rs_yaw" default="0.0"/> <arg name="rs_pitch" default="0.0"/> <arg name="rs_roll" default="0.0"/>
  <arg name="aruco_from_driver" default="true"
       doc="true: camera_aruco = camera_color_optical_frame; false: camera_link -> camera_aruco from aruco_*"/>
  <arg name="aruco_x" default="0.0"/> <arg name="aruco_y" default="0.015"/> <arg name="aruco_z" default="0.0"/>
  <arg name="aruco_yaw" default="-1.5707963267948966"/> <arg name="aruco_pitch" default="0.0"/>
  <arg name="aruco_roll" default="-1.5707963267948966"/>

  <param name="use_sim_time" value="$(arg use_sim_time)"/>

  <node if="$(eval arg('camera_mount') and not arg('realsense'))" pkg="tf2_ros"
        type="static_transform_publisher" name="camera_mount_tf"
        args="$(arg cam_x) $(arg cam_y) $(arg cam_z) $(arg cam_yaw) $(arg cam_pitch) $(arg cam_roll) $(arg cam_parent) camera_aruco"/>
  <!-- roslaunch-check passes with realsense2_camera absent: it skips an include whose if is false -->
  <include if="$(arg realsense)" file="$(find realsense2_camera)/launch/rs_camera.launch">
    <arg name="serial_no" value="$(arg rs_serial_no)"/>
    <arg name="color_width" value="1280"/> <arg name="color_height" value="720"/>
    <arg name="color_fps" value="30"/> <arg name="enable_depth" value="false"/>
  </include>
  <node if="$(arg realsense)" pkg="tf2_ros" type="static_transform_publisher" name="camera_link_tf"
        args="$(arg rs_x) $(arg rs_y) $(arg rs_z) $(arg rs_yaw) $(arg rs_pitch) $(arg rs_roll) $(arg cam_parent) camera_link"/>
  <node if="$(eval arg('realsense') and arg('aruco_from_driver'))" pkg="tf2_ros"
        type="static_transform_publisher" name="camera_aruco_tf"
        args="0 0 0 0 0 0 camera_color_optical_frame camera_aruco"/>
  <node if="$(eval arg('realsense') and not arg('aruco_from_driver'))" pkg="tf2_ros"
        type="static_transform_publisher" name="camera_aruco_tf"
        args="$(arg aruco_x) $(arg aruco_y) $(arg aruco_z) $(arg aruco_yaw) $(arg aruco_pitch) $(arg aruco_roll) camera_link camera_aruco"/>
  <group if="$(arg display_frames)">
    <node if="$(eval not (arg('publish_tf') and not arg('noise')))" pkg="tf2_ros"
          type="static_transform_publisher" name="map_to_odom_tf" args="0 0 0 0 0 0 map odom"/>
    <node unless="$(arg publish_tf)" pkg="tf2_ros" type="static_transform_publisher" name="map_to_odom_noise_tf"
          args="0 0 0 0 0 0 map odom_noise"/>
  </group>

  <!-- detector: images -> /ar_detector/ar_markers (launch/detector.launch; its image topics default
       to realsense2_camera's /camera/color/image_raw and camera_info) -->
  <include unless="$(eval arg('detector') == 'none')" file="$(find ar_markers_correction)/launch/detector.launch">
    <arg name="detector" value="$(arg detector)"/>
    <arg name="marker_size" value="$(arg marker_size)"/>
    <arg name="dictionary" value="$(arg dictionary)"/>
    <arg name="image" value="$(arg image)"/>
    <arg name="camera_info" value="$(arg camera_info)"/>
    <arg name="camera_frame" value="$(arg camera_frame)"/>
  </include>
  <include file="$(find ar_markers_correction)/launch/dataGetter.launch">
    <arg name="correction" value="$(arg correction)"/>
    <arg name="calibration_file" value="$(arg calibration_file)"/>
    <arg name="accepted_ids" value="$(arg accepted_ids)"/>
    <arg name="target_frame" value="$(arg base_frame)"/>
  </include>
  <include if="$(arg noise)" file="$(find ar_markers_correction)/launch/odomNoise.launch">
    <arg name="seed" value="$(arg noise_seed)"/>
  </include>
  <include file="$(find ar_markers_correction)/launch/turtlebotEKF.launch">
    <arg name="odom_topic" value="$(arg odom_topic)"/>
    <arg name="odom_frame" value="$(arg odom_frame)"/>
    <arg name="publish_tf" value="$(arg publish_tf)"/>
    <arg name="transform_tolerance" value="$(arg transform_tolerance)"/>
    <arg name="base_frame" value="$(arg base_frame)"/>
    <arg name="mode" value="$(arg mode)"/>
    <arg name="frame_update" value="$(arg frame_update)"/>
    <arg name="pose_on_frame" value="$(arg pose_on_frame)"/>
    <arg name="filter_file" value="$(arg filter_file)"/>
    <arg name="ekf_params" value="$(arg ekf_params)"/>
    <arg name="map_file" value="$(arg map_file)"/>
    <arg name="smoother" value="$(arg smoother)"/>
    <arg name="smoother_period" value="$(arg smoother_period)"/>
  </include>
  <include if="$(arg rviz)" file="$(find ar_markers_correction)/launch/rviz.launch"/>
</launch>
