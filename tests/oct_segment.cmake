# Tests of OCT segment. OpenCV reads the pictures back independently of the code under test.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs)

sclera_test(oct_segment_tests
  SOURCES
    oct/segmentation_graph_test.cc
    oct/segmentation_test.cc
    oct/segmentation_model_test.cc
    oct/randomized_segmentation_test.cc
    support/randomized_scan.cc
  LIBS sclera::geometry ${OpenCV_LIBS})
target_include_directories(oct_segment_tests SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

# The full domain-randomized segmentation sweep (the acceptance set): the subset's file
# built with SCLERA_FULL_SWEEP in a program of its own, labelled `sweep`, so that the ordinary
# run (ctest -LE sweep) leaves it out. Run it with: ctest -L sweep --output-on-failure
sclera_test(oct_segment_sweep_tests
  SOURCES oct/randomized_segmentation_test.cc support/randomized_scan.cc
  LIBS sclera::geometry
  DEFINITIONS SCLERA_FULL_SWEEP=1
  LABEL sweep)

# Fixed-weight ONNX models for the learned-model path, built at build time by Debian's
# python3-onnx (tests/support/make_onnx_model.py; no training, no downloads). The interpreter
# must have the onnx module: the one CMake finds first, else /usr/bin/python3.
find_package(Python3 COMPONENTS Interpreter)
set(_sclera_onnx_python "")
foreach(_candidate IN ITEMS "${Python3_EXECUTABLE}" /usr/bin/python3)
  if(_candidate AND EXISTS "${_candidate}" AND NOT _sclera_onnx_python)
    execute_process(COMMAND "${_candidate}" -c "import onnx, numpy"
                    RESULT_VARIABLE _onnx_missing OUTPUT_QUIET ERROR_QUIET)
    if(_onnx_missing EQUAL 0)
      set(_sclera_onnx_python "${_candidate}")
    endif()
  endif()
endforeach()
set(_model_dir "${CMAKE_CURRENT_BINARY_DIR}/models")
if(_sclera_onnx_python)
  set(_script "${CMAKE_CURRENT_SOURCE_DIR}/support/make_onnx_model.py")
  # edges.onnx: channel 0 dark-to-bright, channel 1 bright-to-dark (synthetic B-scans).
  # ilm.onnx: one dark-to-bright channel with 5-row windows (the ILM of a 384-sample retina).
  add_custom_command(
    OUTPUT "${_model_dir}/edges.onnx" "${_model_dir}/ilm.onnx"
    COMMAND ${CMAKE_COMMAND} -E make_directory "${_model_dir}"
    COMMAND "${_sclera_onnx_python}" "${_script}" "${_model_dir}/edges.onnx"
            --half 3 --gain 8 --threshold 0.25 --channel 1 --channel -1
    COMMAND "${_sclera_onnx_python}" "${_script}" "${_model_dir}/ilm.onnx"
            --half 5 --gain 12 --threshold 0.35 --channel 1
    DEPENDS "${_script}"
    COMMENT "Building the test ONNX surface models")
  add_custom_target(oct_segment_models DEPENDS "${_model_dir}/edges.onnx" "${_model_dir}/ilm.onnx")
  add_dependencies(oct_segment_tests oct_segment_models)
  target_compile_definitions(oct_segment_tests PRIVATE SCLERA_TEST_MODEL_DIR="${_model_dir}")
else()
  message(STATUS "oct_segment_tests: no Python with the onnx module; the ONNX tests will skip")
  target_compile_definitions(oct_segment_tests PRIVATE SCLERA_TEST_MODEL_DIR="")
endif()
