# Execution: the 1 kHz executor and the run record (SQLite, written from its own thread through
# a lock-free queue).
find_package(SQLite3 REQUIRED)
find_package(Boost 1.74 REQUIRED)  # header-only: boost::lockfree

add_library(sclera_execution
  execution/executor.cc
  execution/run_record.cc
  execution/run_plots.cc
)
add_library(sclera::execution ALIAS sclera_execution)
target_include_directories(sclera_execution PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sclera_execution
  PUBLIC sclera::planning sclera::hw sclera::geometry Eigen3::Eigen Threads::Threads
  PRIVATE SQLite::SQLite3 Boost::headers fmt::fmt sclera_warnings)
# run_plots.cc draws PNG pictures of a run with OpenCV, which stays private: no OpenCV type
# appears in a header (SYSTEM: OpenCV's headers warn under C++20, and warnings are errors).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
target_include_directories(sclera_execution SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(sclera_execution PRIVATE ${OpenCV_LIBS})
