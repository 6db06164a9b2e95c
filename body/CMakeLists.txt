# MakeHuman's assets: loading, shaping, skinning, clothes, BVH motion, measurements.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
embody_add_library(embody_body
  SOURCES ${sources}
  PUBLIC_DEPS embody_core
  PRIVATE_DEPS nlohmann_json::nlohmann_json)
