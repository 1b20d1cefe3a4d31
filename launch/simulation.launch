<launch>
  <!-- The live simulator (simulator_node.py) and the whole system (corrector.launch):
         mode:=detections  the simulator publishes /ar_detector/ar_markers itself (its camera
                           bias and noise model), as the simulated bags do; no detector
         mode:=images      it renders the markers into /camera/color/image_raw + camera_info
                           and a detector finds them: detector:=opencv (ours, the default) or
                           detector:=aruco_ros (aruco_ros' marker_publisher + our adapter;
                           aruco_ros must be built, docs/realsense.md §6)
       It publishes /clock (use_sim_time) and can run faster than real time (rate_scale). -->
  <arg name="world" default="$(find ar_markers_correction)/config/worlds/gazebo_sim.yaml"/>
  <arg name="mode" default="detections" doc="detections | images"/>
  <arg name="seed" default="0" doc="deprecated alias of sim_seed"/>
  <arg name="sim_seed" default="$(arg seed)" doc="seed of the simulation (camera noise, outliers)"/>
  <arg name="laps" default="1" doc="laps of the route; 0 = until duration"/>
  <arg name="duration" default="0" doc="s of simulated time; 0 = until the laps are done"/>
  <arg name="rate_scale" default="1.0" doc="simulated seconds per wall second"/>
  <arg name="end_action" default="hold"
       doc="hold (stay parked) | shutdown (the simulator exits at the end and, being required,
            takes the whole launch down with it)"/>
  <arg name="image_rate" default="10.0" doc="Hz (images mode)"/>
  <arg name="image_scale" default="0.5" doc="image size / 1280x720 (images mode)"/>
  <arg name="noise_seed" default="-1" doc="seed of the odometry noise (odomNoise); -1 = fresh"/>
  <arg name="detector" default="$(eval 'opencv' if arg('mode') == 'images' else 'none')"
       doc="images mode: opencv | aruco_ros; detections mode: none (the simulator is the detector)"/>
  <arg name="marker_size" default="0.15" doc="detector: side of the black square, m (the renderer's: 0.15)"/>
  <arg name="dictionary" default="DICT_ARUCO_ORIGINAL" doc="detector:=opencv: OpenCV DICT_* name"/>
  <arg name="camera_frame" default="camera_color_optical_frame"
       doc="detector:=aruco_ros: the frame of the rendered images"/>
  <arg name="correction" default="$(eval arg('mode') == 'detections' and 'cirs_real' in arg('world'))"
       doc="the corrector's bias surfaces: on for the detections of the biased real world
            (cirs_real), off for gazebo_sim and for rendered images, which have no bias"/>
  <arg name="accepted_ids" default="[16, 17, 18, 19, 20, 21, 22, 23, 24, 25]"
       doc="both worlds' ids (gazebo_sim has 24 and 25)"/>
  <arg name="rviz" default="$(eval optenv('DISPLAY', '') != '')"/>
  <arg name="ekf_params" default="$(find ar_markers_correction)/config/ekf_sim.yaml"
       doc="EKF overrides for a simulated camera (no calibration residual: σ floor 0.005 m)"/>

  <node pkg="ar_markers_correction" type="simulator_node.py" name="simulator" output="screen"
        required="true">
    <param name="world" value="$(arg world)"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="seed" value="$(arg sim_seed)"/>
    <param name="laps" value="$(arg laps)"/>
    <param name="duration" value="$(arg duration)"/>
    <param name="rate_scale" value="$(arg rate_scale)"/>
    <param name="end_action" value="$(arg end_action)"/>
    <param name="image_rate" value="$(arg image_rate)"/>
    <param name="image_scale" value="$(arg image_scale)"/>
    <remap from="image_raw" to="/camera/color/image_raw"/>
    <remap from="camera_info" to="/camera/color/camera_info"/>
  </node>

  <include file="$(find ar_markers_correction)/launch/corrector.launch">
    <arg name="use_sim_time" value="true"/>
    <arg name="detector" value="$(arg detector)"/>
    <arg name="marker_size" value="$(arg marker_size)"/>
    <arg name="dictionary" value="$(arg dictionary)"/>
    <arg name="camera_frame" value="$(arg camera_frame)"/>
    <arg name="noise_seed" value="$(arg noise_seed)"/>
    <arg name="correction" value="$(arg correction)"/>
    <arg name="accepted_ids" value="$(arg accepted_ids)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="ekf_params" value="$(arg ekf_params)"/>
  </include>
</launch>
