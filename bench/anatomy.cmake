# Speed and memory of the anatomy model: build, validity, clearance and motion checks.
add_executable(anatomy_bench ${CMAKE_CURRENT_LIST_DIR}/anatomy_bench.cc)
target_include_directories(anatomy_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(anatomy_bench PRIVATE SCLERA_DATA_DIR="${SCLERA_DATA_DIR}")
target_link_libraries(anatomy_bench PRIVATE sclera::geometry benchmark::benchmark sclera_warnings)
