# Test support: locating test data, the shared MakeHuman load, small synthetic meshes.
add_library(embody_test_support STATIC support/test_data.cc support/primitives.cc)
target_link_libraries(embody_test_support PUBLIC embody_body GTest::gtest)
target_compile_definitions(embody_test_support PRIVATE
  EMBODY_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

# One ctest name per area; the tests needing MakeHuman data skip when it is absent.
foreach(area model capture tracker display synth)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/*_test.cc)
  if(sources AND TARGET embody_${area})  # no display area without EMBODY_BUILD_DISPLAY
    embody_add_test(${area} SOURCES ${sources}
      DEPS embody_${area} embody_test_support embody_synth embody_tracker nlohmann_json::nlohmann_json)
  endif()
endforeach()

# The command line: version, help of every subcommand, the main job on a bundled
# recording, and a clear error for a missing file.
add_test(NAME apps_version COMMAND embody --version)
set_tests_properties(apps_version PROPERTIES PASS_REGULAR_EXPRESSION "^embody ${PROJECT_VERSION}")
foreach(sub database render replay info train)
  add_test(NAME apps_help_${sub} COMMAND embody ${sub} --help)
  set_tests_properties(apps_help_${sub} PROPERTIES PASS_REGULAR_EXPRESSION "Usage:.*${sub}")
endforeach()
add_test(NAME apps_replay_bundled
  COMMAND embody replay ${PROJECT_SOURCE_DIR}/recordings/walk_side.json --json --quiet)
set_tests_properties(apps_replay_bundled PROPERTIES
  PASS_REGULAR_EXPRESSION "\"frames\":75.*\"silhouette_status\":\\{\"ok\":75\\}")
add_test(NAME apps_help_eval_model COMMAND embody eval model --help)
set_tests_properties(apps_help_eval_model PROPERTIES PASS_REGULAR_EXPRESSION "Usage:.*model.*--json")
add_test(NAME apps_train_missing_database COMMAND embody train --database /nonexistent/db.embodydb --out x.embodymd)
set_tests_properties(apps_train_missing_database PROPERTIES
  PASS_REGULAR_EXPRESSION "error: .*/nonexistent/db.embodydb")
add_test(NAME apps_eval_missing_model COMMAND embody eval model --model /nonexistent/m.embodymd)
set_tests_properties(apps_eval_missing_model PROPERTIES PASS_REGULAR_EXPRESSION "error: .*/nonexistent/m.embodymd")
add_test(NAME apps_replay_missing COMMAND embody replay /nonexistent/clip.json)
set_tests_properties(apps_replay_missing PROPERTIES WILL_FAIL TRUE)
add_test(NAME apps_replay_missing_message COMMAND embody replay /nonexistent/clip.json)
set_tests_properties(apps_replay_missing_message PROPERTIES
  PASS_REGULAR_EXPRESSION "error: .*/nonexistent/clip.json")
set_tests_properties(apps_version apps_replay_bundled apps_replay_missing apps_replay_missing_message
  PROPERTIES LABELS "apps;fast")

# The installed package: installs this tree into a scratch prefix, then builds and runs a
# consumer of find_package(embody) against it (tests/package/).
set(package_targets embody_core embody_body embody_model embody_capture embody_tracker
  embody_synth embody)
if(TARGET embody_display)
  list(APPEND package_targets embody_display)
endif()
list(JOIN package_targets "," package_targets)
set(package_sanitize_flags "")
if(EMBODY_SANITIZE)
  set(package_sanitize_flags "-fsanitize=address,undefined")
endif()
add_test(NAME package COMMAND ${CMAKE_COMMAND}
  -DEMBODY_BUILD=${PROJECT_BINARY_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/package
  -DTARGETS=${package_targets} -DRECORDING=${PROJECT_SOURCE_DIR}/recordings/walk_side.json
  -DCXX=${CMAKE_CXX_COMPILER} -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
  -DSANITIZE_FLAGS=${package_sanitize_flags}
  -P ${CMAKE_CURRENT_SOURCE_DIR}/package/run_package_test.cmake)
set_tests_properties(package PROPERTIES LABELS "package;slow")
