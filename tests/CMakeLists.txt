include(GoogleTest)

# One test program per source folder; each test file mirrors the code it checks.
# LABEL puts the program's tests under a ctest label (`sweep`: the long sweeps, which the
# ordinary run leaves out, with a 2-hour timeout); DEFINITIONS are compile definitions.
function(sclera_test name)
  cmake_parse_arguments(T "" "LABEL" "SOURCES;LIBS;DEFINITIONS" ${ARGN})
  add_executable(${name} ${T_SOURCES} support/test_data.cc)
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main sclera_warnings)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    SCLERA_DATA_DIR="${SCLERA_DATA_DIR}"
    SCLERA_BINARY="$<TARGET_FILE:sclera>" ${T_DEFINITIONS})
  set(properties "")
  if(T_LABEL)
    set(properties PROPERTIES LABELS ${T_LABEL} TIMEOUT 7200)
  endif()
  # Test names carry their program's name, so that `ctest -R geometry_tests` selects one program.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_PREFIX "${name}." ${properties})
endfunction()

sclera_test(geometry_tests
  SOURCES
    geometry/calibrated_arm_test.cc
    geometry/dh_chain_test.cc
    geometry/rigid_transform_test.cc
    geometry/robot_description_test.cc
    geometry/spm_arm_test.cc
    geometry/units_test.cc
  LIBS sclera::geometry)

sclera_test(oct_tests
  SOURCES oct/eye_phantom_test.cc oct/recorded_eye_test.cc
  LIBS sclera::geometry)

sclera_test(hw_tests
  SOURCES hw/cia402_test.cc hw/encoder_test.cc hw/fault_injection_test.cc
    hw/identification_test.cc hw/no_allocation_test.cc hw/simulated_arm_test.cc support/allocation_counter.cc
    hw/simulated_stage_test.cc
  LIBS sclera::hw)

sclera_test(engine_tests
  SOURCES engine/cli_test.cc
  LIBS sclera::engine GTest::gmock)
add_dependencies(engine_tests sclera)

include(${CMAKE_CURRENT_SOURCE_DIR}/oct_io.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/oct_localize.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/oct_segment.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/anatomy_tools.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/anatomy.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/anatomy_export.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/calibration.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/planning.cmake OPTIONAL)

sclera_test(tasks_tests
  SOURCES tasks/docking_test.cc tasks/faults_test.cc tasks/globe_test.cc tasks/incision_test.cc
    tasks/lens_extraction_test.cc tasks/subretinal_injection_test.cc tasks/task_file_test.cc
    support/synthetic_scan.cc
  LIBS sclera::tasks)
include(${CMAKE_CURRENT_SOURCE_DIR}/procedures.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/execution.cmake OPTIONAL)
