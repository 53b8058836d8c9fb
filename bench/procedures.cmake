# The procedures' dry runs end to end on a 512 × 128 × 1024 eye.
add_executable(procedures_bench procedures_bench.cc)
target_include_directories(procedures_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(procedures_bench PRIVATE SCLERA_DATA_DIR="${SCLERA_DATA_DIR}")
target_link_libraries(procedures_bench
  PRIVATE sclera::engine benchmark::benchmark fmt::fmt sclera_warnings)
