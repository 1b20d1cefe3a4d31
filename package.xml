<?xml version="1.0"?>
<package format="3">
  <name>ar_markers_correction</name>
  <version>0.1.0</version>
  <description>
    EKF-SLAM localization of a TurtleBot 2 from wheel odometry and ArUco markers seen by an
    Intel RealSense camera: marker bias correction and uncertainty model (dataGetter), odometry
    noise injector (odomNoise), velocity EKF, integrator and EKF-SLAM (turtlebotEKF), an OpenCV
    ArUco detector, a simulator of the thesis' two environments, calibration tools, evaluation
    and a student practice.
  </description>
  <maintainer email="dev@ar-markers-correction.invalid">ar_markers_correction developers</maintainer>
  <license>BSD</license>

  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <exec_depend>message_runtime</exec_depend>

  <exec_depend>rospy</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>rviz</exec_depend>
  <!-- the RealSense driver, used only with corrector.launch realsense:=true (docs/realsense.md) -->
  <exec_depend>realsense2_camera</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- the practice grader reads the student's notebook (scripts/grade_practice) -->
  <exec_depend>python3-nbformat</exec_depend>
  <!-- the tools generate the messages themselves in a clone without a workspace -->
  <exec_depend>genpy</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>genpy</test_depend>

  <export>
  </export>
</package>
