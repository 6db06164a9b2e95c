# The package test: builds the installed targets, installs them to a fresh prefix, checks
# that no internal header went with them, then configures, builds and runs the consumer
# in this folder against the prefix alone.
#   cmake -DEMBODY_BUILD=<build tree> -DWORK=<scratch dir> -DTARGETS=<a,b,...>
#         -DRECORDING=<recording.json> [-DCXX=<compiler>] [-DBUILD_TYPE=<type>]
#         [-DSANITIZE_FLAGS=<flags>] -P run_package_test.cmake
cmake_minimum_required(VERSION 3.25)

function(run what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE result)
  if(NOT result EQUAL 0)
    message(FATAL_ERROR "package test: ${what} failed (${result}): ${ARGN}")
  endif()
endfunction()

foreach(var EMBODY_BUILD WORK TARGETS RECORDING)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "package test: -D${var}= is required")
  endif()
endforeach()
string(REPLACE "," ";" targets "${TARGETS}")
set(prefix ${WORK}/prefix)
file(REMOVE_RECURSE ${WORK})

run("building ${TARGETS}" ${CMAKE_COMMAND} --build ${EMBODY_BUILD} --target ${targets})
run("install" ${CMAKE_COMMAND} --install ${EMBODY_BUILD} --prefix ${prefix})

file(GLOB_RECURSE internal RELATIVE ${prefix} ${prefix}/include/*internal.h)
if(internal)
  message(FATAL_ERROR "package test: internal headers installed: ${internal}")
endif()
foreach(file include/embody/core/mesh.h include/embody/model/bilinear_model.h
        include/embody/capture/frame_source.h lib/cmake/embody/embodyConfig.cmake bin/embody)
  if(NOT EXISTS ${prefix}/${file})
    message(FATAL_ERROR "package test: ${file} not installed")
  endif()
endforeach()

set(configure_args -DCMAKE_PREFIX_PATH=${prefix} -DCMAKE_FIND_PACKAGE_NO_PACKAGE_REGISTRY=ON)
if(CXX)
  list(APPEND configure_args -DCMAKE_CXX_COMPILER=${CXX})
endif()
if(BUILD_TYPE)
  list(APPEND configure_args -DCMAKE_BUILD_TYPE=${BUILD_TYPE})
endif()
if(SANITIZE_FLAGS)  # the static libraries were built with them: the consumer links alike
  list(APPEND configure_args "-DCMAKE_CXX_FLAGS=${SANITIZE_FLAGS}"
    "-DCMAKE_EXE_LINKER_FLAGS=${SANITIZE_FLAGS}")
endif()
get_filename_component(consumer_source ${CMAKE_CURRENT_LIST_FILE} DIRECTORY)
run("consumer configure" ${CMAKE_COMMAND} -S ${consumer_source} -B ${WORK}/consumer ${configure_args})
run("consumer build" ${CMAKE_COMMAND} --build ${WORK}/consumer)
run("consumer run" ${WORK}/consumer/consumer ${RECORDING})
run("installed embody --version" ${prefix}/bin/embody --version)
