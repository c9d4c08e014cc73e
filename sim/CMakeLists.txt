add_library(cavsim_sim assembly.cpp elasticity.cpp nonlinear_elasticity.cpp nonlinear_static.cpp tangent_solver.cpp cavity_volume.cpp linear_static.cpp touch_compliance.cpp footprint_coupling.cpp sensor_model.cpp indentation_sweep.cpp response_table.cpp inverse.cpp neural_network.cpp trace.cpp sparse_solver_cholmod.cpp ordering_cache.cpp worker_processes.cpp self_contact.cpp)
add_library(cavsim::sim ALIAS cavsim_sim)
target_include_directories(cavsim_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(cavsim_sim PUBLIC cavsim::mesher Eigen3::Eigen PRIVATE Cholmod::Cholmod LAPACK::LAPACK OpenMP::OpenMP_CXX CGAL::CGAL)
# Eigen's headers take about 3.5 s to parse per file on the slower 2-core machine: parsed
# once per target instead.
target_precompile_headers(cavsim_sim PRIVATE <Eigen/Core> <Eigen/Sparse>)
