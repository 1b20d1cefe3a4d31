<launch>
  <!-- Velocity EKF -> integrator -> EKF-SLAM (turtlebotEKF.py) -->
  <arg name="odom_topic" default="/odomNoise" doc="/odom when the noise node is off"/>
  <arg name="publish_tf" default="false" doc="publish map -> odom_frame (REP 105)"/>
  <arg name="odom_frame" default="odom_noise" doc="frame of the odometry on odom_topic"/>
  <arg name="transform_tolerance" default="0.1" doc="s, map -> odom_frame is future-dated by this"/>
  <arg name="base_frame" default="base_link" doc="robot frame (base_footprint on the Kobuki)"/>
  <arg name="mode" default="slam" doc="slam | localization (on map_file)"/>
  <arg name="filter_file" default="" doc="a student's filter classes (Python file)"/>
  <arg name="frame_update" default="" doc="sequential | joint (a frame's sightings in one stacked update: many markers in view); '' = the params' (sequential)"/>
  <arg name="pose_on_frame" default="" doc="true: ~pose again at once when a marker frame is applied (same stamp, not on tf); '' = the params' (false)"/>
  <arg name="map_file" default="" doc="save / restore the landmark map in this YAML file"/>
  <arg name="smoother" default="false" doc="record the run; ~smooth re-estimates it with all the data"/>
  <arg name="smoother_period" default="0.0" doc="s between automatic smoothings (0 = on request)"/>
  <arg name="params" default="$(find ar_markers_correction)/config/ekf.yaml"/>
  <arg name="extra_params" default="" doc="deprecated alias of ekf_params"/>
  <arg name="ekf_params" default="$(arg extra_params)" doc="a YAML loaded after params (e.g. config/ekf_sim.yaml)"/>
  <node pkg="ar_markers_correction" type="turtlebotEKF.py" name="turtlebotEKF" output="screen">
    <rosparam file="$(arg params)" command="load"/>
    <rosparam if="$(eval arg('ekf_params') != '')" file="$(arg ekf_params)" command="load"/>
    <param name="publish_tf" value="$(arg publish_tf)"/>
    <param name="odom_frame" value="$(arg odom_frame)"/>
    <param name="transform_tolerance" type="double" value="$(arg transform_tolerance)"/>
    <param name="base_frame" value="$(arg base_frame)"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="filter_file" value="$(arg filter_file)"/>
    <param if="$(eval arg('frame_update') != '')" name="frame_update" value="$(arg frame_update)"/>
    <param if="$(eval arg('pose_on_frame') != '')" name="pose_on_frame" type="bool" value="$(arg pose_on_frame)"/>
    <param name="map_file" value="$(arg map_file)"/>
    <param name="smoother" value="$(arg smoother)"/>
    <param name="smoother_period" value="$(arg smoother_period)"/>
    <remap from="odom" to="$(arg odom_topic)"/>
    <remap from="correctedPosition" to="/correctedPosition"/>
  </node>
</launch>
