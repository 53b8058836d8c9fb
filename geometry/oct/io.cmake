# Sources of the OCT volume readers and writers (added to sclera_geometry).
# zlib inflates/deflates NRRD gzip data; OpenCV's imgcodecs reads and writes TIFF stacks.
# Both stay private: no zlib or OpenCV type appears in a public header.
find_package(ZLIB REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)

target_sources(sclera_geometry PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/nrrd.cc
  ${CMAKE_CURRENT_LIST_DIR}/tiff_stack.cc
  ${CMAKE_CURRENT_LIST_DIR}/volume_io.cc
)
target_include_directories(sclera_geometry SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(sclera_geometry PRIVATE ZLIB::ZLIB ${OpenCV_LIBS})
