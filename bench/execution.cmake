add_executable(execution_bench execution_bench.cc)
target_include_directories(execution_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(execution_bench PRIVATE SCLERA_DATA_DIR="${SCLERA_DATA_DIR}")
target_link_libraries(execution_bench PRIVATE sclera::execution sclera::hw benchmark::benchmark
  fmt::fmt sclera_warnings)
