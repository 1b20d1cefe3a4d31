<launch>
  <!-- The marker corrector (dataGetter.py): /ar_detector/ar_markers -> /correctedPosition -->
  <arg name="calibration_file" default="$(find ar_markers_correction)/config/calibration_thesis.yaml"/>
  <arg name="correction" default="true" doc="false: bias surfaces off (deviation model kept)"/>
  <arg name="camera_frame" default="camera_aruco"/>
  <arg name="target_frame" default="base_link"/>
  <arg name="accepted_ids" default="[16, 17, 18, 19, 20, 21, 22, 23]" doc="ArUco ids kept (YAML list)"/>
  <arg name="params" default="$(find ar_markers_correction)/config/corrector.yaml"
       doc="YAML with the other parameters (accepted_ids, max_range, tf_timeout, ...)"/>
  <node pkg="ar_markers_correction" type="dataGetter.py" name="ar_marker_corrector" output="screen">
    <rosparam file="$(arg params)" command="load"/>
    <param name="calibration_file" value="$(arg calibration_file)"/>
    <param name="correction" value="$(arg correction)"/>
    <param name="camera_frame" value="$(arg camera_frame)"/>
    <param name="target_frame" value="$(arg target_frame)"/>
    <rosparam param="accepted_ids" subst_value="true">$(arg accepted_ids)</rosparam>
  </node>
</launch>
