add_library(sclera_geometry
  io/text_file.cc
  io/units.cc
  io/yaml_reader.cc
  kinematics/calibrated_arm.cc
  kinematics/dh_chain.cc
  kinematics/ik_result.cc
  kinematics/joint_limits.cc
  kinematics/spm_arm.cc
  math/rigid_transform.cc
  oct/eye_phantom.cc
  oct/recorded_eye.cc
  oct/volume.cc
  robot/robot_description.cc
)
add_library(sclera::geometry ALIAS sclera_geometry)
target_include_directories(sclera_geometry PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sclera_geometry
  PUBLIC Eigen3::Eigen yaml-cpp Threads::Threads
  PRIVATE fmt::fmt sclera_warnings)

# OCT volume files (NRRD, TIFF stacks) and their fuzzing live in their own list.
include(${CMAKE_CURRENT_SOURCE_DIR}/oct/io.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/oct/localize.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/oct/segment.cmake OPTIONAL)

# Anatomy occupancy model, tools, collision and clearance.
include(${CMAKE_CURRENT_SOURCE_DIR}/anatomy/tools.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/anatomy/anatomy.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/anatomy/export.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/calibration/calibration.cmake OPTIONAL)
