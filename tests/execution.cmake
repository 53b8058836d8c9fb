# Tests of execution: the executor on the simulated robot, the run record, its plots.
sclera_test(execution_tests
  SOURCES execution/executor_test.cc execution/run_record_test.cc support/allocation_counter.cc
  LIBS sclera::execution GTest::gmock)
# run_plots_test reads the pictures back with OpenCV, independently of the code under test.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs)
target_sources(execution_tests PRIVATE execution/run_plots_test.cc)
target_include_directories(execution_tests SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(execution_tests PRIVATE ${OpenCV_LIBS})
