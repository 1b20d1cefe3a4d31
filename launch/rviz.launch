<launch>
  <!-- rviz with the thesis' view (landmarks, EKF-SLAM pose and path, ground truth /odom, noisy
       odometry /odomNoise) plus the corrected detections, which corrected_markers_viz turns from
       the custom PointArray /correctedPosition into markers on /correctedPosition/markers. -->
  <arg name="config" default="$(find ar_markers_correction)/rviz/ekf_slam.rviz"/>
  <arg name="detections" default="true" doc="false: no corrected_markers_viz helper node"/>
  <node pkg="rviz" type="rviz" name="rviz" args="-d $(arg config)" required="false"/>
  <node if="$(arg detections)" pkg="ar_markers_correction" type="corrected_markers_viz.py"
        name="corrected_markers_viz"/>
</launch>
