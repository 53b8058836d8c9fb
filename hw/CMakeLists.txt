add_library(sclera_hw
  encoder.cc
)
add_library(sclera::hw ALIAS sclera_hw)
target_include_directories(sclera_hw PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sclera_hw PUBLIC sclera::geometry PRIVATE sclera_warnings)
