int32 id                                 # ArUco id of the marker
geometry_msgs/PointStamped position      # corrected marker position (x, y, z)
geometry_msgs/PointStamped deviation     # standard deviation of x, y, z
