# Execution: the run record (SQLite, written from its own thread through a lock-free queue).
find_package(SQLite3 REQUIRED)
find_package(Boost 1.74 REQUIRED)  # header-only: boost::lockfree

add_library(sclera_execution
  execution/run_record.cc
)
add_library(sclera::execution ALIAS sclera_execution)
target_include_directories(sclera_execution PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sclera_execution
  PUBLIC Eigen3::Eigen Threads::Threads
  PRIVATE SQLite::SQLite3 Boost::headers fmt::fmt sclera_warnings)
