<launch>
  <!-- The ArUco detector: camera images -> /ar_detector/ar_markers (the corrector's input).
         detector:=opencv     our cv2.aruco node (aruco_detector.py, node ar_detector; lazy: it
                              reads images only while /ar_detector/* has subscribers)
         detector:=aruco_ros  aruco_ros' marker_publisher + our adapter (aruco_ros_adapter.py)
       aruco_ros is not in Debian: its nodes are under if="detector == 'aruco_ros'", which is
       false at the default, so roslaunch-check (make launch-check) never looks for them;
       test/test_detector_launch.py loads the aruco_ros configurations.
       Defaults: realsense2_camera's colour topics. -->
  <arg name="detector" default="opencv" doc="opencv | aruco_ros"/>
  <arg name="image" default="/camera/color/image_raw" doc="sensor_msgs/Image topic"/>
  <arg name="camera_info" default="/camera/color/camera_info" doc="sensor_msgs/CameraInfo topic"/>
  <arg name="dictionary" default="DICT_ARUCO_ORIGINAL" doc="OpenCV DICT_* name (opencv only: aruco_ros has none)"/>
  <arg name="marker_size" default="0.15" doc="side of the black marker square, m"/>
  <arg name="camera_frame" default="camera_color_optical_frame" doc="aruco_ros: the image's optical frame"/>
  <arg name="params" default="$(find ar_markers_correction)/config/detector.yaml"/>

  <node if="$(eval arg('detector') == 'opencv')" pkg="ar_markers_correction" type="aruco_detector.py"
        name="ar_detector" output="screen">
    <rosparam file="$(arg params)" command="load"/>
    <param name="dictionary" value="$(arg dictionary)"/>
    <param name="marker_size" value="$(arg marker_size)"/>
    <remap from="image" to="$(arg image)"/>
    <remap from="camera_info" to="$(arg camera_info)"/>
  </node>

  <group if="$(eval arg('detector') == 'aruco_ros')">
    <!-- aruco_ros' marker_publisher (the ArUco library). It has no dictionary parameter: the
         library's default, ALL_DICTS, tries every dictionary, the small ones first, and misreads
         some ARUCO_ORIGINAL tags (marker 24 read as 177 in 114 of 780 sightings, also as 42 and
         149; 25 as 97, 22 as 163): keep the corrector's accepted_ids to your markers; the EKF's
         landmark initialisation refuses sporadic ids and ids at a mapped landmark's place.
         Its ranges need their own calibration (1.2 % short at 640x360). Poses in the camera
         frame (reference_frame empty). Building it where there is no binary package:
         docs/realsense.md §6. -->
    <node pkg="aruco_ros" type="marker_publisher" name="aruco_marker_publisher">
      <remap from="/camera_info" to="$(arg camera_info)"/>
      <remap from="/image" to="$(arg image)"/>
      <param name="image_is_rectified" value="true"/>
      <param name="marker_size" value="$(arg marker_size)"/>
      <param name="reference_frame" value=""/>
      <param name="camera_frame" value="$(arg camera_frame)"/>
    </node>
    <node pkg="ar_markers_correction" type="aruco_ros_adapter.py" name="aruco_ros_adapter" output="screen">
      <param name="marker_size" value="$(arg marker_size)"/>
      <remap from="aruco_markers" to="/aruco_marker_publisher/markers"/>
    </node>
  </group>
</launch>
