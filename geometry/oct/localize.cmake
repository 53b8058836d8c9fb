# Sources of OCT localize (added to sclera_geometry): the tool in an OCT volume (paper, Sec.
# "Tooltip Localization"), the tool and the retina beneath its tip in single B-scans (for
# supervision) and the volume localization's pictures (WriteLocalizationPictures, declared in
# tool_localization.h). OpenCV (drawing, PNG) stays private: no OpenCV type appears in a header.
# io.cmake links OpenCV already; it is found and linked here too so that this list stands on
# its own (SYSTEM: OpenCV's headers warn under C++20, and warnings are errors).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
target_sources(sclera_geometry PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/bscan_perception.cc
  ${CMAKE_CURRENT_LIST_DIR}/localization_pictures.cc
  ${CMAKE_CURRENT_LIST_DIR}/tool_localization.cc
)
target_include_directories(sclera_geometry SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(sclera_geometry PRIVATE ${OpenCV_LIBS})
