# Sources of OCT segment (added to sclera_geometry): graph-search segmentation of the anatomy
# surfaces, the learned-model path (ONNX through OpenCV's dnn module) and pictures of the result
# (OpenCV imgcodecs). OpenCV stays private: no OpenCV type appears in a public header.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs dnn)

target_sources(sclera_geometry PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/segmentation.cc
  ${CMAKE_CURRENT_LIST_DIR}/segmentation_bscan.cc
  ${CMAKE_CURRENT_LIST_DIR}/segmentation_graph.cc
  ${CMAKE_CURRENT_LIST_DIR}/segmentation_model.cc
  ${CMAKE_CURRENT_LIST_DIR}/segmentation_pictures.cc
)
# SYSTEM: OpenCV's headers warn under C++20 and warnings are errors.
target_include_directories(sclera_geometry SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(sclera_geometry PRIVATE ${OpenCV_LIBS})
