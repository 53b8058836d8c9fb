add_executable(kinematics_bench kinematics_bench.cc)
target_include_directories(kinematics_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(kinematics_bench PRIVATE SCLERA_DATA_DIR="${SCLERA_DATA_DIR}")
target_link_libraries(kinematics_bench PRIVATE sclera::geometry benchmark::benchmark sclera_warnings)
