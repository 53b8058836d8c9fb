find_package(OpenCV 4 REQUIRED COMPONENTS core)

add_library(sclera_hw
  cia402.cc
  cycle_pacer.cc
  encoder.cc
  fault_injection.cc
  identification.cc
  interfaces.cc
  simulated_arm.cc
  simulated_stage.cc
  step_response.cc
)
add_library(sclera::hw ALIAS sclera_hw)
target_include_directories(sclera_hw PUBLIC ${PROJECT_SOURCE_DIR})
# OpenCV (cv::dft for the identification) stays private: no OpenCV type in a public header.
target_include_directories(sclera_hw SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(sclera_hw
  PUBLIC sclera::geometry
  PRIVATE ${OpenCV_LIBS} fmt::fmt sclera_warnings)
