# Sources of the anatomy model's exports (added to sclera_geometry): OctoMap .bt/.ot trees for
# octovis, PLY surfaces for MeshLab, and PNG pictures of the labels (anatomy_export.h).
# OpenCV (drawing, PNG) stays private: no OpenCV type appears in a header. It is found and
# linked here too so that this list stands on its own (SYSTEM: OpenCV's headers warn under
# C++20, and warnings are errors).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
target_sources(sclera_geometry PRIVATE ${CMAKE_CURRENT_LIST_DIR}/anatomy_export.cc)
target_include_directories(sclera_geometry SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(sclera_geometry PRIVATE ${OpenCV_LIBS})
