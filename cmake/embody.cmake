# One helper makes every embody library: embody_<folder>, exported as embody::<folder>,
# headers included as "folder/name.h" from the project root in the build tree and from
# <prefix>/include/embody once installed.
function(embody_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  set(include_dirs $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${EMBODY_INSTALL_INCLUDEDIR}>)
  if(NOT ARG_SOURCES)  # header-only so far
    add_library(${name} INTERFACE)
    target_include_directories(${name} INTERFACE ${include_dirs})
    target_link_libraries(${name} INTERFACE ${ARG_PUBLIC_DEPS})
  else()
    add_library(${name} STATIC ${ARG_SOURCES})
    target_include_directories(${name} PUBLIC ${include_dirs})
    target_link_libraries(${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
    target_compile_definitions(${name} PUBLIC EMBODY_VERSION="${PROJECT_VERSION}")
  endif()
  string(REGEX REPLACE "^embody_" "" export_name ${name})
  set_target_properties(${name} PROPERTIES EXPORT_NAME ${export_name})
  add_library(embody::${export_name} ALIAS ${name})
  embody_install_library(${name})
endfunction()

# Installs a library into the embody export set with its folder's public headers: every
# *.h except internal.h and *_internal.h, which stay inside the library.
function(embody_install_library name)
  install(TARGETS ${name} EXPORT embodyTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    INCLUDES DESTINATION ${EMBODY_INSTALL_INCLUDEDIR})
  get_filename_component(folder ${CMAKE_CURRENT_SOURCE_DIR} NAME)
  install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/
    DESTINATION ${EMBODY_INSTALL_INCLUDEDIR}/${folder}
    FILES_MATCHING PATTERN "*.h"
    PATTERN "internal.h" EXCLUDE
    PATTERN "*_internal.h" EXCLUDE)
endfunction()

# One GoogleTest executable per area (or per named group of an area's sources),
# registered as one ctest name. Its main (embody_test_main, tests/support/gtest_main.cc)
# exits with 77 when every test skipped, which ctest shows as skipped; a run with some
# tests skipped passes (GoogleTest lists them). LABELS: the area and "fast" or "slow".
# One entry per program rather than gtest_discover_tests: the MakeHuman load, the
# tracking topology and the small databases are built once per program, not per test.
function(embody_add_test area)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;LABELS" ${ARGN})
  set(exe embody_${area}_tests)
  add_executable(${exe} ${ARG_SOURCES})
  target_link_libraries(${exe} PRIVATE ${ARG_DEPS} embody_test_main GTest::gtest)
  target_compile_definitions(${exe} PRIVATE
    EMBODY_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    EMBODY_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
  add_test(NAME ${area} COMMAND ${exe})
  set_tests_properties(${area} PROPERTIES SKIP_RETURN_CODE 77)
  if(ARG_LABELS)
    set_tests_properties(${area} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()
