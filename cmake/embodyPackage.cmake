# The installed package: find_package(embody) gives embody::core, embody::body,
# embody::model, embody::capture, embody::tracker, embody::display (its viewer when built
# with EMBODY_BUILD_DISPLAY) and embody::synth. The libraries are static, so
# embodyConfig.cmake finds their private dependencies too: the consumer's link line needs
# them.
include(CMakePackageConfigHelpers)

install(EXPORT embodyTargets NAMESPACE embody:: DESTINATION ${EMBODY_INSTALL_CMAKEDIR})

# What this build linked, for the config to look for the same.
set(EMBODY_PACKAGE_HAVE_DISPLAY ${EMBODY_BUILD_DISPLAY})
if(TARGET SuiteSparse::CHOLMOD)
  set(EMBODY_PACKAGE_HAVE_CHOLMOD ON)
else()
  set(EMBODY_PACKAGE_HAVE_CHOLMOD OFF)
endif()
if(LIBCAMERA_FOUND)
  set(EMBODY_PACKAGE_HAVE_LIBCAMERA ON)
else()
  set(EMBODY_PACKAGE_HAVE_LIBCAMERA OFF)
endif()

configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/embodyConfig.cmake.in
  ${PROJECT_BINARY_DIR}/embodyConfig.cmake
  INSTALL_DESTINATION ${EMBODY_INSTALL_CMAKEDIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/embodyConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES
  ${PROJECT_BINARY_DIR}/embodyConfig.cmake
  ${PROJECT_BINARY_DIR}/embodyConfigVersion.cmake
  ${PROJECT_SOURCE_DIR}/cmake/embodyCholmod.cmake
  DESTINATION ${EMBODY_INSTALL_CMAKEDIR})
