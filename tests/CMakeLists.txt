file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(cavsim_tests main.cpp ${TEST_SOURCES})
target_link_libraries(cavsim_tests PRIVATE cavsim::designer Catch2::Catch2)
target_compile_definitions(cavsim_tests PRIVATE
  CAVSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" CAVSIM_BINARY="$<TARGET_FILE:cavsim>")
set_target_properties(cavsim_tests PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
add_dependencies(cavsim_tests cavsim cavsim-mesh-worker)

# Fast tests (everything not tagged [slow]) and the slow reference, convergence and stress
# tests, these in two parts: the longer runs beside the other two. One test process keeps
# 1.15 to 1.4 of 2 cores busy (meshing and much of Newton's work run on one), so `ctest -j 2`
# runs the suite in about two thirds of the time (README). COST (seconds alone on the
# 2-core machine of 2026-12-20) makes ctest start the two slow parts first.
add_test(NAME fast COMMAND cavsim_tests "~[slow]" WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
add_test(NAME slow-nonlinear COMMAND cavsim_tests "[slow][nonlinear]" WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
add_test(NAME slow-other COMMAND cavsim_tests "[slow]~[nonlinear]" WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(fast slow-nonlinear slow-other PROPERTIES ENVIRONMENT "CAVSIM_CACHE_DIR=${PROJECT_BINARY_DIR}/mesh-cache")
set_tests_properties(fast PROPERTIES COST 530)
set_tests_properties(slow-nonlinear PROPERTIES COST 1055)
set_tests_properties(slow-other PROPERTIES COST 555)

# Benchmarks for the README (not run by ctest).
add_executable(cavsim_bench bench_foundation.cpp)
target_link_libraries(cavsim_bench PRIVATE cavsim::designer)
target_compile_definitions(cavsim_bench PRIVATE CAVSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(cavsim_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
add_dependencies(cavsim_bench cavsim-mesh-worker)
