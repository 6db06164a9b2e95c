# The synthetic world: population, registered database, CPU renderer, recordings.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
embody_add_library(embody_synth
  SOURCES ${sources}
  PUBLIC_DEPS embody_body embody_model embody_capture opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs opencv_videoio nlohmann_json::nlohmann_json)
