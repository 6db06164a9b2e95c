# SuiteSparse::CHOLMOD: SuiteSparse >= 7 ships a CMake config; Debian's 5.x does not, so
# look for the header and libraries and make the target here. Used by the build and by
# the installed package config (embody_model links it privately, so a consumer of the
# static library needs the same target).
if(NOT TARGET SuiteSparse::CHOLMOD)
  find_package(CHOLMOD CONFIG QUIET)
endif()
if(NOT TARGET SuiteSparse::CHOLMOD)
  find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse)
  find_library(CHOLMOD_LIBRARY cholmod)
  find_library(SUITESPARSE_CONFIG_LIBRARY suitesparseconfig)
  if(CHOLMOD_INCLUDE_DIR AND CHOLMOD_LIBRARY AND SUITESPARSE_CONFIG_LIBRARY)
    add_library(SuiteSparse::CHOLMOD INTERFACE IMPORTED)
    target_include_directories(SuiteSparse::CHOLMOD INTERFACE ${CHOLMOD_INCLUDE_DIR})
    target_link_libraries(SuiteSparse::CHOLMOD INTERFACE
      ${CHOLMOD_LIBRARY} ${SUITESPARSE_CONFIG_LIBRARY})
  endif()
endif()
