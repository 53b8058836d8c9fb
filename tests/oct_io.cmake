# Tests of the OCT volume readers and writers.
# zlib writes hand-made gzip data (truncated, corrupt, with byte skip); OpenCV writes TIFF pages
# independently of the code under test (and colour or float pages it must reject).
find_package(ZLIB REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs)

sclera_test(oct_io_tests
  SOURCES
    oct/nrrd_test.cc
    oct/nrrd_corpus_test.cc
    oct/tiff_stack_test.cc
    oct/volume_io_test.cc
  LIBS sclera::geometry ZLIB::ZLIB ${OpenCV_LIBS})
target_include_directories(oct_io_tests SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# Seed corpus and crash regressions of the NRRD fuzzer (tests/data/nrrd_corpus, nrrd_crashes).
target_compile_definitions(oct_io_tests PRIVATE
  SCLERA_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
