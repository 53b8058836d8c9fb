# Tests of OCT localize: the tool in an OCT volume (paper, Sec. "Tooltip Localization").
# randomized_localization_test.cc runs a seeded subset of the domain-randomized sweep here.
sclera_test(oct_localize_tests
  SOURCES oct/tool_localization_test.cc oct/randomized_localization_test.cc
    support/randomized_scan.cc
  LIBS sclera::geometry)

# The full domain-randomized sweep (the acceptance set): the same file built with
# SCLERA_FULL_SWEEP in a program of its own, labelled `sweep`, so that the ordinary run
# (ctest -LE sweep) leaves it out. Run it with: ctest -L sweep --output-on-failure
add_executable(oct_localize_sweep_tests oct/randomized_localization_test.cc
  support/randomized_scan.cc)
target_link_libraries(oct_localize_sweep_tests PRIVATE sclera::geometry GTest::gtest_main
  sclera_warnings)
target_include_directories(oct_localize_sweep_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(oct_localize_sweep_tests PRIVATE SCLERA_FULL_SWEEP=1)
gtest_discover_tests(oct_localize_sweep_tests DISCOVERY_TIMEOUT 60
  TEST_PREFIX "oct_localize_sweep_tests."
  PROPERTIES LABELS sweep TIMEOUT 7200)
