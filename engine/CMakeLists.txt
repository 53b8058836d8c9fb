include(${CMAKE_CURRENT_SOURCE_DIR}/planning/planning.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/execution/execution.cmake)

add_library(sclera_engine
  cli/anatomy_commands.cc
  cli/calibration_commands.cc
  cli/cli.cc
  cli/eye_input.cc
  cli/hw_commands.cc
  cli/kinematics_commands.cc
  cli/oct_commands.cc
  cli/parse.cc
  cli/plan_command.cc
  cli/record_commands.cc
  cli/run_command.cc
  procedures/procedure_execution.cc
  procedures/procedure_plan.cc
)
add_library(sclera::engine ALIAS sclera_engine)
target_include_directories(sclera_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(sclera_engine PRIVATE SCLERA_DATA_DIR="${SCLERA_DATA_DIR}")
target_link_libraries(sclera_engine
  PUBLIC sclera::planning sclera::execution sclera::tasks sclera::hw sclera::geometry
  PRIVATE CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt sclera_warnings)

add_executable(sclera main.cc)
target_link_libraries(sclera PRIVATE sclera::engine sclera_warnings)
