file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(cavsim_tests main.cpp ${TEST_SOURCES})
target_link_libraries(cavsim_tests PRIVATE cavsim::designer Catch2::Catch2)
target_compile_definitions(cavsim_tests PRIVATE
  CAVSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" CAVSIM_BINARY="$<TARGET_FILE:cavsim>")
set_target_properties(cavsim_tests PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
add_dependencies(cavsim_tests cavsim cavsim-mesh-worker)
# The test drivers call into the libraries, which keep the build type's optimisation; at
# -O1 they compile in about two thirds of the time (tests/main.cpp, Catch2's runner: 35
# against 54 s on the slower 2-core machine).
target_compile_options(cavsim_tests PRIVATE $<$<CONFIG:Release>:-O1>)
# Catch2's, Eigen's and the JSON library's headers parsed once for the target, not per file;
# main.cpp includes Catch2 with its runner switched on, so it keeps its own parse, at -O0:
# the runner's own code is not where a test spends its time (32 -> 23 s to compile).
target_precompile_headers(cavsim_tests PRIVATE <catch2/catch.hpp> <Eigen/Core> <Eigen/Sparse> <nlohmann/json.hpp>)
set_source_files_properties(main.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON COMPILE_OPTIONS -O0)

# One ctest test per test case, so that `ctest -j N` keeps N cores busy to the end (three
# large groups left one slow group running alone for half the suite). Labels: `fast` (not
# tagged [slow]) and `slow` (`ctest -L fast`). The slow cases get a COST so that ctest
# starts them first; `--warn NoTests` fails a case whose name no longer matches. Each
# process runs OpenMP and OpenBLAS on one thread: the test meshes are small, a second
# thread made them no faster (a 2 739-node corotational press: 39.4 s on one thread, 40.6 s
# on two) and took the core another test needed.
include(Catch)
catch_discover_tests(cavsim_tests TEST_SPEC "~[slow]" TEST_LIST cavsim_fast_tests EXTRA_ARGS --warn NoTests
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} PROPERTIES LABELS fast)
catch_discover_tests(cavsim_tests TEST_SPEC "[slow]" TEST_LIST cavsim_slow_tests EXTRA_ARGS --warn NoTests
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} PROPERTIES LABELS slow COST 100)
# The discovered lists exist only when ctest reads the generated files: a file included
# after them sets what catch_discover_tests cannot pass (a list-valued ENVIRONMENT).
set(test_environment "CAVSIM_CACHE_DIR=${PROJECT_BINARY_DIR}/mesh-cache;OMP_NUM_THREADS=1;OPENBLAS_NUM_THREADS=1")
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/test_environment.cmake
  "set_tests_properties(\${cavsim_fast_tests} \${cavsim_slow_tests} PROPERTIES ENVIRONMENT \"${test_environment}\")\n")
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/test_environment.cmake)

# Benchmarks for the README (not run by ctest).
add_executable(cavsim_bench bench_foundation.cpp)
target_link_libraries(cavsim_bench PRIVATE cavsim::designer)
target_compile_definitions(cavsim_bench PRIVATE CAVSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(cavsim_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
add_dependencies(cavsim_bench cavsim-mesh-worker)
