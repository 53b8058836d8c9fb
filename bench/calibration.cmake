# Speed of calibration: CT, CT+FK and tool re-calibration on simulated measurements.
add_executable(calibration_bench ${CMAKE_CURRENT_LIST_DIR}/calibration_bench.cc)
target_include_directories(calibration_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(calibration_bench PRIVATE SCLERA_DATA_DIR="${SCLERA_DATA_DIR}")
target_link_libraries(calibration_bench PRIVATE sclera::geometry benchmark::benchmark sclera_warnings)
