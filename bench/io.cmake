# OCT volume file speed and memory (NRRD gzip/raw load and save of a 64 MiB OCT-like volume).
add_executable(io_bench ${CMAKE_CURRENT_LIST_DIR}/io_bench.cc)
target_include_directories(io_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(io_bench PRIVATE sclera::geometry benchmark::benchmark sclera_warnings)
