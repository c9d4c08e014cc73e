add_library(cavsim_designer commands.cpp response_cache.cpp evaluate.cpp traces.cpp explore.cpp exploration_outputs.cpp)
add_library(cavsim::designer ALIAS cavsim_designer)
target_include_directories(cavsim_designer PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(cavsim_designer PUBLIC cavsim::reports PRIVATE NLopt::nlopt OpenMP::OpenMP_CXX)
target_precompile_headers(cavsim_designer PRIVATE <Eigen/Core> <nlohmann/json.hpp>)  # as in sim/CMakeLists.txt

add_executable(cavsim main.cpp)
# The command-line front end only parses options (CLI11, header-only and slow to compile);
# the work is in the libraries.
set_source_files_properties(main.cpp PROPERTIES COMPILE_OPTIONS $<$<CONFIG:Release>:-O1>)
target_link_libraries(cavsim PRIVATE cavsim::designer CLI11::CLI11)
set_target_properties(cavsim PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
add_dependencies(cavsim cavsim-mesh-worker)
