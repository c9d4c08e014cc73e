add_library(cavsim_layouts layout_toml.cpp validate.cpp generators.cpp geometry2d.cpp files.cpp)
add_library(cavsim::layouts ALIAS cavsim_layouts)
target_include_directories(cavsim_layouts PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(cavsim_layouts PRIVATE tomlplusplus::tomlplusplus)
