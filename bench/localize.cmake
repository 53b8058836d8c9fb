# Tool localization speed in a full-size OCT volume scan (512 × 128 × 1024 uint8).
add_executable(localize_bench ${CMAKE_CURRENT_LIST_DIR}/localize_bench.cc)
target_include_directories(localize_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(localize_bench PRIVATE sclera::geometry benchmark::benchmark sclera_warnings)

# Per-B-scan perception for supervision (one 512 × 1024 uint8 B-scan and a B5 cluster).
add_executable(bscan_bench ${CMAKE_CURRENT_LIST_DIR}/bscan_bench.cc)
target_include_directories(bscan_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bscan_bench PRIVATE sclera::geometry benchmark::benchmark sclera_warnings)
