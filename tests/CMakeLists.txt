# Test support. embody_test_support: data directories, scratch directories and small
# synthetic meshes, on core only. embody_test_makehuman: the shared MakeHuman load
# (tests/support/test_data.h), on body. embody_test_main: GoogleTest's main that reports
# an all-skipped run to ctest as skipped (cmake/embody.cmake).
add_library(embody_test_support STATIC support/data_dirs.cc support/primitives.cc)
target_link_libraries(embody_test_support PUBLIC embody_core GTest::gtest)
target_compile_definitions(embody_test_support PRIVATE
  EMBODY_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
add_library(embody_test_makehuman STATIC support/test_data.cc)
target_link_libraries(embody_test_makehuman PUBLIC embody_test_support embody_body)
add_library(embody_test_main STATIC support/gtest_main.cc)
target_link_libraries(embody_test_main PUBLIC GTest::gtest)

# One test program per area, linking that layer and what is below it. Sources that need
# a layer above their area's are integration tests with their own program (below), so
# that the area's program links its layer only. Labels: "fast" runs in the developer's
# inner loop (scripts/test.sh --fast), "slow" loads and shapes MakeHuman bodies or trains
# models.
set(core_deps embody_core embody_test_support)
set(core_speed fast)
set(body_deps embody_body embody_test_makehuman)
set(body_speed slow)
set(model_deps embody_model embody_test_support nlohmann_json::nlohmann_json)
set(model_speed fast)
# bilinear_model_test.cc trains on small databases made by synth's builder from MakeHuman
# bodies: model + body + synth, in the program model_training.
set(model_integration model/bilinear_model_test.cc)
set(capture_deps embody_capture embody_test_support)
set(capture_speed fast)
# capture: the recordings the tracker's tests replay.
set(tracker_deps embody_tracker embody_capture embody_test_support)
set(tracker_speed fast)
set(display_deps embody_display embody_test_support)
if(NOT EMBODY_BUILD_DISPLAY)  # no viewer to open
  set(display_integration display/viewer_test.cc)
endif()
set(display_speed fast)
# sequence_test.cc checks rendered recordings with the tracker's silhouette extraction
# (what the tracker will see), so synth's program links the tracker too.
set(synth_deps embody_synth embody_tracker embody_test_makehuman nlohmann_json::nlohmann_json)
set(synth_speed slow)
# The model evaluation trains models and evaluates the default one: the slowest program.
set(synth_integration synth/model_evaluation_test.cc)

set(areas core body model capture tracker synth)
if(TARGET embody_display)  # a build without the viewer has no display tests
  list(APPEND areas display)
endif()
foreach(area ${areas})
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/*_test.cc)
  foreach(integration ${${area}_integration})
    list(REMOVE_ITEM sources ${CMAKE_CURRENT_SOURCE_DIR}/${integration})
  endforeach()
  if(sources)
    embody_add_test(${area} SOURCES ${sources} DEPS ${${area}_deps} LABELS "${area};${${area}_speed}")
  endif()
endforeach()
embody_add_test(model_training SOURCES model/bilinear_model_test.cc
  DEPS embody_model embody_synth embody_test_makehuman nlohmann_json::nlohmann_json
  LABELS "model;slow")
# The default model's accuracy against the baseline of `embody eval model --json`.
embody_add_test(model_evaluation SOURCES synth/model_evaluation_test.cc
  DEPS embody_synth embody_test_makehuman nlohmann_json::nlohmann_json
  LABELS "synth;slow")
target_compile_definitions(embody_model_evaluation_tests PRIVATE
  EMBODY_BASELINE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/baselines")
# The image fit on bodies of the default model, rendered by synth's camera (an
# independent rasteriser), and `embody eval fit` on one MakeHuman subject: tracker +
# synth, skipped without the default model (and MakeHuman, for the evaluation).
embody_add_test(fit SOURCES fit/image_fit_test.cc fit/fit_evaluation_test.cc fit/model_refinement_test.cc
  fit/pose_tracking_test.cc
  DEPS embody_tracker embody_synth embody_test_support embody_test_makehuman
       nlohmann_json::nlohmann_json
  LABELS "tracker;slow")
target_compile_definitions(embody_fit_tests PRIVATE
  EMBODY_FIT_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fit/data")

# Scheduling for parallel runs (scripts/test.sh): the slow programs first, so that they
# share the cores from the start (relative minutes of a release run).
set_tests_properties(synth model_training model_evaluation PROPERTIES COST 5)
set_tests_properties(body PROPERTIES COST 1)
# The image fit runs several full fits (minutes under the sanitizers): early, beside synth.
set_tests_properties(fit PROPERTIES COST 3)

# The command line: version, help of every subcommand, the main job on a bundled
# recording, and a clear error for a missing file.
add_test(NAME apps_version COMMAND embody --version)
set_tests_properties(apps_version PROPERTIES PASS_REGULAR_EXPRESSION "^embody ${PROJECT_VERSION}")
foreach(sub database render replay info train fit devices)
  add_test(NAME apps_help_${sub} COMMAND embody ${sub} --help)
  set_tests_properties(apps_help_${sub} PROPERTIES PASS_REGULAR_EXPRESSION "Usage:.*${sub}")
endforeach()
add_test(NAME apps_replay_bundled
  COMMAND embody replay ${PROJECT_SOURCE_DIR}/recordings/walk_side.json --json --quiet)
set_tests_properties(apps_replay_bundled PROPERTIES
  PASS_REGULAR_EXPRESSION "\"frames\":75.*\"silhouette_status\":\\{\"ok\":75\\}")
# The camera list, on a machine with or without cameras: blocks of name and backend, or
# the sentence saying there is none; --json one array of {name, ...}, empty or not.
add_test(NAME apps_devices COMMAND embody devices)
set_tests_properties(apps_devices PROPERTIES PASS_REGULAR_EXPRESSION
  "backend: (v4l2|libcamera)|no cameras found \\(looked for /dev/video\\* capture nodes and libcamera cameras\\)")
add_test(NAME apps_devices_json COMMAND embody devices --json)
set_tests_properties(apps_devices_json PROPERTIES PASS_REGULAR_EXPRESSION
  "\\[(\\]|\\{\"name\":\"(/dev/|libcamera:))")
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
add_test(NAME apps_fit_missing COMMAND embody fit /nonexistent/fit.json)
set_tests_properties(apps_fit_missing PROPERTIES PASS_REGULAR_EXPRESSION "error: .*/nonexistent/fit.json")
add_test(NAME apps_eval_fit_unknown_case COMMAND embody eval fit --cases frontal,nope)
set_tests_properties(apps_eval_fit_unknown_case PROPERTIES PASS_REGULAR_EXPRESSION "error: eval fit: unknown case \"nope\"")
add_test(NAME apps_eval_fit_unknown_scale COMMAND embody eval fit --scales floor,metres)
set_tests_properties(apps_eval_fit_unknown_scale PROPERTIES PASS_REGULAR_EXPRESSION "error: eval fit: unknown scale reference \"metres\"")
add_test(NAME apps_eval_fit_records_unwritable
  COMMAND embody eval fit --subjects 1 --cases frontal --records /nonexistent/records.jsonl)
set_tests_properties(apps_eval_fit_records_unwritable PROPERTIES
  PASS_REGULAR_EXPRESSION "error: eval fit: cannot write the records file /nonexistent/records.jsonl")
# Every command-line test takes about a second at most (the bundled replay: a few).
get_property(tests DIRECTORY PROPERTY TESTS)
list(FILTER tests INCLUDE REGEX "^apps_")
set_tests_properties(${tests} PROPERTIES LABELS "apps;fast")

# The installed package: installs this tree into a scratch prefix, then builds and runs a
# consumer of find_package(embody) against it (tests/package/). The release build's job:
# the sanitizer build would rebuild and install every library again for the same check.
if(NOT EMBODY_SANITIZE)
  set(package_targets embody_core embody_body embody_model embody_capture embody_tracker
    embody_synth embody)
  if(TARGET embody_display)
    list(APPEND package_targets embody_display)
  endif()
  list(JOIN package_targets "," package_targets)
  add_test(NAME package COMMAND ${CMAKE_COMMAND}
    -DEMBODY_BUILD=${PROJECT_BINARY_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/package
    -DTARGETS=${package_targets} -DRECORDING=${PROJECT_SOURCE_DIR}/recordings/walk_side.json
    -DCXX=${CMAKE_CXX_COMPILER} -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/package/run_package_test.cmake)
  set_tests_properties(package PROPERTIES LABELS "package;slow")
endif()
