# Test-only copy of aruco_ros' aruco_msgs/Marker.msg (the message aruco_ros' marker_publisher
# publishes). Not built: test/test_aruco_ros_adapter.py generates its Python class with genpy.
Header header
uint32 id
geometry_msgs/PoseWithCovariance pose
float64 confidence
