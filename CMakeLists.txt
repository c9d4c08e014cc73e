cmake_minimum_required(VERSION 3.20)
project(cavsim VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)

find_package(Eigen3 3.4 REQUIRED CONFIG)
find_package(OpenMP REQUIRED)
find_package(LAPACK REQUIRED)    # OpenBLAS through Debian's liblapack.so.3 alternative
find_package(tomlplusplus REQUIRED CONFIG)
find_package(nlohmann_json 3 REQUIRED CONFIG)
find_package(CLI11 REQUIRED CONFIG)
find_package(NLopt REQUIRED CONFIG)   # Nelder–Mead for the design refinement
find_package(Catch2 2 REQUIRED CONFIG)
find_package(Gmsh REQUIRED)       # cmake/FindGmsh.cmake
find_package(Cholmod REQUIRED)    # cmake/FindCholmod.cmake
find_package(CGAL 5 REQUIRED CONFIG)  # self-contact checks of cavity walls (sim/self_contact.cpp only)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

add_subdirectory(layouts)
add_subdirectory(mesher)
add_subdirectory(sim)
add_subdirectory(reports)
add_subdirectory(designer)

enable_testing()
add_subdirectory(tests)
