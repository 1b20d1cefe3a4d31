# The EKF-SLAM landmark map (published latched by turtlebotEKF.py on ~map).
std_msgs/Header header          # stamp of the last filter step, frame of the map
Landmark[] landmarks
