<launch>
  <arg name="config" default="$(find ar_markers_correction)/rviz/ekf_slam.rviz"/>
  <node pkg="rviz" type="rviz" name="rviz" args="-d $(arg config)" required="false"/>
</launch>
