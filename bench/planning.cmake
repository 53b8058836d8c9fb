# Speed of planning: plan + optimize + validate a long intraocular move, and a re-plan after the
# eye moved, on the analytic anterior-segment scene of the tests.
add_executable(planning_bench ${CMAKE_CURRENT_LIST_DIR}/planning_bench.cc
  ${PROJECT_SOURCE_DIR}/tests/support/planning_scenes.cc ${PROJECT_SOURCE_DIR}/tests/support/test_data.cc)
target_include_directories(planning_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(planning_bench PRIVATE SCLERA_DATA_DIR="${SCLERA_DATA_DIR}")
target_link_libraries(planning_bench PRIVATE sclera::planning benchmark::benchmark sclera_warnings)
# OMPL benchmark logs (Planner Arena's format) comparing planners on the tests' scenes.
add_executable(planner_arena ${CMAKE_CURRENT_LIST_DIR}/planner_arena.cc
  ${PROJECT_SOURCE_DIR}/tests/support/planning_scenes.cc ${PROJECT_SOURCE_DIR}/tests/support/test_data.cc)
target_include_directories(planner_arena PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(planner_arena PRIVATE SCLERA_DATA_DIR="${SCLERA_DATA_DIR}")
target_link_libraries(planner_arena PRIVATE sclera::planning sclera_warnings)
