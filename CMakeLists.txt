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

generate_messages(
  DEPENDENCIES
  std_msgs
  geometry_msgs
)

catkin_package(
  CATKIN_DEPENDS message_runtime std_msgs geometry_msgs
)

# Executables: node shims and tools (each a thin shim calling a main()).
file(GLOB AMC_SCRIPTS RELATIVE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/scripts/*)
catkin_install_python(PROGRAMS ${AMC_SCRIPTS}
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
