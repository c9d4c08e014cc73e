add_library(cavsim_mesher mesh_layout.cpp mesh_size.cpp tet_mesh.cpp tet_shape.cpp)
add_library(cavsim::mesher ALIAS cavsim_mesher)
target_include_directories(cavsim_mesher PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(cavsim_mesher PUBLIC cavsim::layouts Eigen3::Eigen)

# The only program that links gmsh: cavsim and the tests mesh through it.
add_executable(cavsim-mesh-worker mesh_worker_main.cpp gmsh_mesher.cpp)
target_link_libraries(cavsim-mesh-worker PRIVATE cavsim::mesher Gmsh::Gmsh)
set_target_properties(cavsim-mesh-worker PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
