# Builds livestock_perception as a ROS 2 package: clone the repository into a colcon
# workspace's src/ and `colcon build` generates the messages in msg/ (so that
# `ros2 topic echo /barn/body_size` decodes what the nodes publish), builds the Rust nodes
# with cargo and installs them for `ros2 run`, and installs launch_configs/ for
# `ros2 launch`.
cmake_minimum_required(VERSION 3.8)
project(livestock_perception)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/BodySize.msg"
  DEPENDENCIES std_msgs
)

# The Rust nodes and tools, built with cargo and installed where `ros2 run` looks, and
# the launch files where `ros2 launch livestock_perception barn.launch.yaml` finds them.
find_program(CARGO cargo REQUIRED)
set(LP_RUST_TARGET_DIR ${CMAKE_CURRENT_BINARY_DIR}/cargo)
set(LP_BINARIES camera_driver filter segmenter vfh_classifier icp_stitcher mesher measurer bag topic launch make_scenarios calibrate scan accuracy make_mesh_animal vfh_library register)
add_custom_target(${PROJECT_NAME}_rust ALL
  COMMAND ${CARGO} build --release --locked --bins --target-dir ${LP_RUST_TARGET_DIR}
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  COMMENT "Building the Rust nodes with cargo"
  VERBATIM)
foreach(bin ${LP_BINARIES})
  install(PROGRAMS ${LP_RUST_TARGET_DIR}/release/${bin} DESTINATION lib/${PROJECT_NAME})
endforeach()
install(DIRECTORY launch_configs DESTINATION share/${PROJECT_NAME})

ament_export_dependencies(rosidl_default_runtime)
ament_package()
