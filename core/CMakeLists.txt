# The bottom layer every other may use: the error type, mesh and camera types, body
# measurements, mesh and polygon geometry, the portable random generator.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
embody_add_library(embody_core
  SOURCES ${sources}
  PUBLIC_DEPS Eigen3::Eigen)
