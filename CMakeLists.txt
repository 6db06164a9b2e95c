cmake_minimum_required(VERSION 3.25)
project(embody VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(EMBODY_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(EMBODY_BUILD_TESTS "Build the GoogleTest suites" ON)
option(EMBODY_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(EMBODY_BUILD_DISPLAY "Build the GLFW/OpenGL display library and the CLI's --display" ON)
option(EMBODY_WERROR "Treat compiler warnings as errors" OFF)

add_compile_options(-Wall -Wextra)
if(EMBODY_WERROR)
  add_compile_options(-Werror)
endif()
if(EMBODY_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio video photo)
find_package(nlohmann_json 3 REQUIRED)
find_package(meshoptimizer REQUIRED)
find_package(CLI11 REQUIRED)
if(EMBODY_BUILD_DISPLAY)
  find_package(glfw3 3.3 REQUIRED)
  find_package(OpenGL REQUIRED)
endif()
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBCAMERA IMPORTED_TARGET libcamera)
find_package(Threads REQUIRED)
# CHOLMOD (SuiteSparse) for the Poisson rebuild's sparse Cholesky, linked privately to
# embody_model; without it model/poisson.cc uses Eigen's SimplicialLLT.
option(EMBODY_WITH_CHOLMOD "Use CHOLMOD for the Poisson rebuild when it is found" ON)
if(EMBODY_WITH_CHOLMOD)
  include(cmake/embodyCholmod.cmake)
endif()
if(TARGET SuiteSparse::CHOLMOD)
  message(STATUS "Poisson rebuild: CHOLMOD")
else()
  message(STATUS "Poisson rebuild: CHOLMOD not found or disabled, using Eigen's SimplicialLLT")
endif()

# Installed layout: libraries in lib/, headers in include/embody/<folder>/ (so that
# consumers include "core/mesh.h" as the tree does), the package in lib/cmake/embody/.
include(GNUInstallDirs)
set(EMBODY_INSTALL_INCLUDEDIR ${CMAKE_INSTALL_INCLUDEDIR}/embody)
set(EMBODY_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/embody)

include(cmake/embody.cmake)

# Layers, bottom to top: core; body (MakeHuman assets) and model (the bilinear model) on
# core; capture, tracker and display (optional: EMBODY_BUILD_DISPLAY) on core. synth is
# the synthetic world (database, renderer, recordings) used by tools and tests; apps
# wires them.
add_subdirectory(core)
add_subdirectory(body)
add_subdirectory(model)
add_subdirectory(capture)
add_subdirectory(tracker)
add_subdirectory(display)
add_subdirectory(synth)
add_subdirectory(apps)
include(cmake/embodyPackage.cmake)

if(EMBODY_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(EMBODY_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
