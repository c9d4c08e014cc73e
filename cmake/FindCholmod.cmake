# CHOLMOD from Debian's libsuitesparse-dev (no CMake config shipped). CHOLMOD's own
# dependencies are linked explicitly because the static order matters on some systems.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse)
find_library(CHOLMOD_LIBRARY NAMES cholmod)
foreach(dep amd camd colamd ccolamd suitesparseconfig)
  string(TOUPPER ${dep} DEP)
  find_library(${DEP}_LIBRARY NAMES ${dep})
  list(APPEND CHOLMOD_DEPS ${${DEP}_LIBRARY})
endforeach()
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(Cholmod DEFAULT_MSG CHOLMOD_LIBRARY CHOLMOD_INCLUDE_DIR)
if(Cholmod_FOUND AND NOT TARGET Cholmod::Cholmod)
  add_library(Cholmod::Cholmod UNKNOWN IMPORTED)
  set_target_properties(Cholmod::Cholmod PROPERTIES
    IMPORTED_LOCATION "${CHOLMOD_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${CHOLMOD_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "${CHOLMOD_DEPS}")
endif()
