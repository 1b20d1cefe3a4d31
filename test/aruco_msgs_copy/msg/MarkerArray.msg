# Test-only copy of aruco_ros' aruco_msgs/MarkerArray.msg (see Marker.msg).
Header header
aruco_msgs/Marker[] markers
