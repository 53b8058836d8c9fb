# Tests of the anatomy model's exports: OctoMap trees, PLY surfaces, PNG pictures. OctoMap reads
# the trees and OpenCV the pictures back, independently of the code under test.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs)

sclera_test(anatomy_export_tests SOURCES anatomy/anatomy_export_test.cc
  LIBS sclera::geometry ${OpenCV_LIBS})
target_include_directories(anatomy_export_tests SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
