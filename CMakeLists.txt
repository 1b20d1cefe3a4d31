cmake_minimum_required(VERSION 3.0.2)
project(ar_markers_correction)

find_package(catkin REQUIRED COMPONENTS
  message_generation
  std_msgs
  geometry_msgs
)

catkin_python_setup()

add_message_files(
  FILES
  BetterPoints.msg
  Landmark.msg
  LandmarkArray.msg
  PointArray.msg
)

add_service_files(
  FILES
  SetPose.srv
)

generate_messages(
  DEPENDENCIES
  std_msgs
  geometry_msgs
)

catkin_package(
  CATKIN_DEPENDS message_runtime std_msgs geometry_msgs
)

# Executables: node shims and tools (each a thin shim calling a main()).
# test/test_package_files.py checks that this list is every file of scripts/.
catkin_install_python(PROGRAMS
  scripts/aruco_detector.py
  scripts/aruco_ros_adapter.py
  scripts/corrected_markers_viz.py
  scripts/dataGetter.py
  scripts/demo
  scripts/estimate_noise
  scripts/evaluate
  scripts/fit_calibration
  scripts/generate_aruco_models
  scripts/grade_practice
  scripts/measure_marker
  scripts/mrclam_to_bag
  scripts/odomNoise.py
  scripts/options_doc
  scripts/run_offline
  scripts/simulate_bag
  scripts/simulator_node.py
  scripts/turtlebotEKF.py
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)

install(DIRECTORY launch config rviz
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}
)

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  file(GLOB AMC_ROSTESTS RELATIVE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/test/*.test)
  foreach(T ${AMC_ROSTESTS})
    add_rostest(${T})
  endforeach()
endif()
