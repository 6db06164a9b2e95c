# One helper makes every embody library: embody_<folder>, headers included as
# "folder/name.h" from the project root.
function(embody_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  if(NOT ARG_SOURCES)  # header-only so far
    add_library(${name} INTERFACE)
    target_include_directories(${name} INTERFACE ${PROJECT_SOURCE_DIR})
    target_link_libraries(${name} INTERFACE ${ARG_PUBLIC_DEPS})
    return()
  endif()
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_definitions(${name} PUBLIC EMBODY_VERSION="${PROJECT_VERSION}")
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
