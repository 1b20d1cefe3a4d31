<launch>
  <!-- The system on the real TurtleBot 2 (docs/robot.md): no odometry noise injector, the EKF
       reads the robot's /odom and publishes map -> odom (REP 105, future-dated by
       transform_tolerance as AMCL does), so that map -> odom -> base_footprint is the chain
       move_base and every tf consumer sees.
         roslaunch ar_markers_correction robot.launch realsense:=true map_file:=$HOME/lab.yaml
             mode:=slam (default) maps the markers; map_file is written every 10 s and at exit
         roslaunch ar_markers_correction robot.launch realsense:=true map_file:=$HOME/lab.yaml mode:=localization
             localizes on that map (never writes it; ~save_map does on request)
       The Kobuki base (/odom and odom -> base_footprint) and its URDF (base_footprint ->
       base_link) come from the robot's own bring-up, started separately (docs/robot.md).
       sim:=true replaces the robot by the live simulator (simulator_node.py: /odom and
       odom -> base_link, detections of config/worlds/gazebo_sim.yaml), with base_frame
       base_link and simulated time: the same chain, for test/robot*.test. -->
  <arg name="sim" default="false" doc="true: the live simulator instead of the robot (simulated time)"/>
  <arg name="mode" default="slam" doc="slam (build the map) | localization (on map_file, robot pose only)"/>
  <arg name="frame_update" default="" doc="sequential | joint (one stacked update per frame: many markers in view); '' = config/ekf.yaml's"/>
  <arg name="pose_on_frame" default="" doc="true: ~pose again at once when a marker frame is applied (same stamp, not on tf); '' = config/ekf.yaml's"/>
  <arg name="map_file" default="" doc="the landmark map (YAML): written in mode slam, read in both modes"/>
  <arg name="transform_tolerance" default="0.1" doc="s, map -> odom is stamped this much after its pose"/>
  <arg name="base_frame" default="$(eval 'base_link' if arg('sim') else 'base_footprint')"
       doc="robot frame of the pose and the corrected markers (Kobuki: base_footprint)"/>
  <arg name="odom_topic" default="/odom" doc="the robot's odometry (nav_msgs/Odometry)"/>
  <arg name="odom_frame" default="odom" doc="frame of odom_topic, the child of map"/>
  <arg name="detector" default="$(eval 'none' if arg('sim') else 'opencv')"
       doc="none (detections from elsewhere) | opencv (our cv2.aruco node) | aruco_ros"/>
  <arg name="realsense" default="false" doc="start the RealSense driver (realsense2_camera, docs/realsense.md)"/>
  <arg name="rs_serial_no" default="" doc="serial number of the camera ('': the first one found)"/>
  <arg name="correction" default="$(eval not arg('sim'))"
       doc="the corrector's bias surfaces (the simulated gazebo_sim camera has no bias)"/>
  <arg name="calibration_file" default="$(find ar_markers_correction)/config/calibration_thesis.yaml"/>
  <arg name="accepted_ids"
       default="$(eval '[16, 17, 18, 19, 20, 21, 22, 23, 24, 25]' if arg('sim') else '[16, 17, 18, 19, 20, 21, 22, 23]')"
       doc="ArUco ids the corrector keeps"/>
  <arg name="ekf_params" default="$(eval find('ar_markers_correction') + '/config/ekf_sim.yaml' if arg('sim') else '')"
       doc="extra EKF parameters (YAML) loaded after config/ekf.yaml"/>
  <arg name="rviz" default="$(eval optenv('DISPLAY', '') != '')" doc="default: on when a display exists"/>
  <!-- camera mount cam_parent -> camera_aruco (optical frame: x right, y down, z forward), as in
       corrector.launch; with realsense:=true the rs_* args place camera_link instead -->
  <arg name="cam_parent" default="base_link" doc="frame the camera is mounted on (the Kobuki URDF's base_link)"/>
  <arg name="camera_mount" default="true" doc="false when tf already has cam_parent -> camera_aruco"/>
  <arg name="cam_x" default="0.10"/> <arg name="cam_y" default="0.0"/> <arg name="cam_z" default="0.20"/>
  <arg name="cam_yaw" default="-1.5707963267948966"/> <arg name="cam_pitch" default="0.0"/>
  <arg name="cam_roll" default="-1.5707963267948966"/>
  <arg name="rs_x" default="0.10"/> <arg name="rs_y" default="0.0"/> <arg name="rs_z" default="0.20"/>
  <arg name="rs_yaw" default="0.0"/> <arg name="rs_pitch" default="0.0"/> <arg name="rs_roll" default="0.0"/>
  <!-- sim:=true only -->
  <arg name="world" default="$(find ar_markers_correction)/config/worlds/gazebo_sim.yaml"/>
  <arg name="sim_seed" default="0" doc="seed of the simulated camera noise"/>
  <arg name="laps" default="1"/> <arg name="duration" default="0"/>
  <arg name="rate_scale" default="1.0" doc="simulated seconds per wall second"/>
  <arg name="sim_start_delay" default="1.0" doc="wall s between the subscribers being there and the start"/>

  <node if="$(arg sim)" pkg="ar_markers_correction" type="simulator_node.py" name="simulator" output="screen">
    <param name="world" value="$(arg world)"/>
    <param name="seed" value="$(arg sim_seed)"/>
    <param name="laps" value="$(arg laps)"/>
    <param name="duration" value="$(arg duration)"/>
    <param name="rate_scale" value="$(arg rate_scale)"/>
    <param name="start_delay" value="$(arg sim_start_delay)"/>
    <param name="odom_frame" value="$(arg odom_frame)"/>
    <param name="base_frame" value="$(arg base_frame)"/>
    <remap from="/odom" to="$(arg odom_topic)"/>
  </node>

  <include file="$(find ar_markers_correction)/launch/corrector.launch">
    <arg name="use_sim_time" value="$(arg sim)"/>
    <arg name="detector" value="$(arg detector)"/>
    <arg name="noise" value="false"/>
    <arg name="odom_topic" value="$(arg odom_topic)"/>
    <arg name="odom_frame" value="$(arg odom_frame)"/>
    <arg name="publish_tf" value="true"/>
    <arg name="display_frames" value="false"/>
    <arg name="transform_tolerance" value="$(arg transform_tolerance)"/>
    <arg name="base_frame" value="$(arg base_frame)"/>
    <arg name="mode" value="$(arg mode)"/>
    <arg name="frame_update" value="$(arg frame_update)"/>
    <arg name="pose_on_frame" value="$(arg pose_on_frame)"/>
    <arg name="map_file" value="$(arg map_file)"/>
    <arg name="correction" value="$(arg correction)"/>
    <arg name="calibration_file" value="$(arg calibration_file)"/>
    <arg name="accepted_ids" value="$(arg accepted_ids)"/>
    <arg name="ekf_params" value="$(arg ekf_params)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="realsense" value="$(arg realsense)"/>
    <arg name="rs_serial_no" value="$(arg rs_serial_no)"/>
    <arg name="cam_parent" value="$(arg cam_parent)"/>
    <arg name="camera_mount" value="$(arg camera_mount)"/>
    <arg name="cam_x" value="$(arg cam_x)"/> <arg name="cam_y" value="$(arg cam_y)"/>
    <arg name="cam_z" value="$(arg cam_z)"/> <arg name="cam_yaw" value="$(arg cam_yaw)"/>
    <arg name="cam_pitch" value="$(arg cam_pitch)"/> <arg name="cam_roll" value="$(arg cam_roll)"/>
    <arg name="rs_x" value="$(arg rs_x)"/> <arg name="rs_y" value="$(arg rs_y)"/>
    <arg name="rs_z" value="$(arg rs_z)"/> <arg name="rs_yaw" value="$(arg rs_yaw)"/>
    <arg name="rs_pitch" value="$(arg rs_pitch)"/> <arg name="rs_roll" value="$(arg rs_roll)"/>
  </include>
</launch>
