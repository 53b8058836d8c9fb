# Speed and peak memory of the anatomy segmentation on 512 × 128 × 1024 synthetic eyes.
add_executable(segment_bench ${CMAKE_CURRENT_LIST_DIR}/segment_bench.cc)
target_include_directories(segment_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(segment_bench PRIVATE sclera::geometry benchmark::benchmark sclera_warnings)
