# One landmark of the EKF-SLAM map.
int32 id                        # ArUco id of the marker
geometry_msgs/Point position    # estimated position in the map frame (m); z = 0
float64[4] covariance           # row-major 2x2 covariance of (x, y), m^2
uint32 observations             # accepted updates since it entered the map
