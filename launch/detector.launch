<launch>
  <!-- The ArUco detector: camera images -> /ar_detector/ar_markers (the corrector's input).
         detector:=opencv     our cv2.aruco node (aruco_detector.py, node ar_detector; lazy: it
                              reads images only while /ar_detector/* has subscribers)
         detector:=aruco_ros  aruco_ros' marker_publisher + our adapter (aruco_ros_adapter.py)
       aruco_ros is not in Debian: its nodes are under if="detector == 'aruco_ros'", which is
       false at the default, so roslaunch-check (make launch-check) never looks for them.
       Defaults: realsense2_camera's colour topics. -->
  <arg name="detector" default="opencv" doc="opencv | aruco_ros"/>
  <arg name="image" default="/camera/color/image_raw" doc="sensor_msgs/Image topic"/>
  <arg name="camera_info" default="/camera/color/camera_info" doc="sensor_msgs/CameraInfo topic"/>
  <arg name="dictionary" default="DICT_ARUCO_ORIGINAL" doc="OpenCV DICT_* name (opencv detector)"/>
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
    <!-- aruco_ros' own detector (the ArUco library; its default dictionary is ARUCO, i.e.
         DICT_ARUCO_ORIGINAL); poses in the camera frame (reference_frame empty) -->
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
