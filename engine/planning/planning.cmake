# Planning: the problem, OMPL path planning, Ipopt trajectory optimization, time sampling and
# validation, re-planning, trajectory files. OMPL and Ipopt stay inside this library.
find_package(ompl 1.5 REQUIRED)
# Debian's OMPL exports no target, and its OMPL_LIBRARIES name Boost libraries libompl-dev does
# not install: link libompl alone.
find_library(SCLERA_OMPL_LIB NAMES ompl PATHS ${OMPL_LIBRARY_DIRS} NO_DEFAULT_PATH REQUIRED)
add_library(sclera_ompl INTERFACE)
target_include_directories(sclera_ompl SYSTEM INTERFACE ${OMPL_INCLUDE_DIRS})
target_link_libraries(sclera_ompl INTERFACE ${SCLERA_OMPL_LIB} Eigen3::Eigen)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)

add_library(sclera_planning
  planning/motion_planner.cc
  planning/path_planner.cc
  planning/planning_problem.cc
  planning/trajectory.cc
  planning/trajectory_io.cc
  planning/trajectory_optimizer.cc
  planning/validation.cc
)
add_library(sclera::planning ALIAS sclera_planning)
target_include_directories(sclera_planning PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sclera_planning
  PUBLIC sclera::geometry nlohmann_json::nlohmann_json
  PRIVATE sclera_ompl PkgConfig::IPOPT fmt::fmt Threads::Threads sclera_warnings)
