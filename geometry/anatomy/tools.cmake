# Surgical tool descriptions (data/tools/*.yaml) and their strict loader.
target_sources(sclera_geometry PRIVATE ${CMAKE_CURRENT_LIST_DIR}/tool_description.cc)
