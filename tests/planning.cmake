# Tests of planning: the problem, path planning, trajectory optimization, validation, re-planning.
sclera_test(planning_tests
  SOURCES
    planning/motion_planner_test.cc
    planning/path_planner_test.cc
    planning/planning_problem_test.cc
    planning/trajectory_optimizer_test.cc
    planning/trajectory_test.cc
    planning/validation_test.cc
    support/planning_scenes.cc
  LIBS sclera::planning)
